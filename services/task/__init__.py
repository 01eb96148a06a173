"""What every task shares: the step runner, per-item context, the run record, the task service base
and the task registry. It knows no task."""
