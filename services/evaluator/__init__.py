"""Ground-truth scoring of a run (the only package that reads simulator ground truth)."""
