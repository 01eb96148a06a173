"""The stock task end to end on the bus, in physics: the robot pulls the board out, takes one
rice ball from the container by the detection and the calibration, displays it on its slot of
the layout, looks at it, pushes the board back in; the evaluator (ground truth) finds it on its
slot, upright, its label out, nothing fallen, and the robot's look said so too. Then the CLI's
refusals."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from cli.main import app
from cli.stock import run_stock
from services.stock.flow import Request
from services.stock.report import by_n

runner = CliRunner()


@pytest.mark.slow
@pytest.mark.timeout(900)  # ~2 min on a quiet machine: the stack, the board out and back
def test_one_rice_ball_is_stocked_onto_its_slot(tmp_path) -> None:
    record = run_stock(
        scene="store_stock",
        layout="store_stock",
        seed=0,
        trials=1,
        requests=[Request(type="rice_ball", n=1)],
        out=tmp_path / "run",
        realtime_factor=0.0,
        quiet=True,
    )
    (trial,) = record.trials
    assert not trial.stopped, trial.stopped
    (o,) = trial.outcomes
    assert o.displayed and o.n == 1, o.skipped_reason
    # on its slot (within 10 mm, upright) with the board pushed back in, nothing fallen
    assert trial.successes == 1 and len(trial.scores) == 1, trial.scores
    assert trial.fell == []
    assert by_n(record.trials) == {1: (1, 1)}
    assert 5.0 < o.arm_sim_s < 40.0  # the arm's first move to the placement (paper: ~20 s)
    # The robot's own check (the wrist camera, the ball's markers) found it on its slot, as far
    # from it as the evaluator did, within 3 mm (the check measures from where the robot
    # pulled the board, the evaluator from where it is; a few tenths of a mm apart here).
    (score,) = trial.scores.values()
    (seen,) = o.checks
    assert o.check_ok is True and seen["seen"] and seen["ok"], o.checks
    assert abs(seen["distance_mm"] - 1e3 * score["distance_m"]) < 3.0, (seen, score)
    assert score["turn_deg"] < 20.0  # its label to the customer
    events = [json.loads(line) for line in (tmp_path / "run" / "events.jsonl").open()]
    done = {(e["step"], e["phase"]) for e in events}
    steps = ("prepare", "grasp", "display", "check", "finish")
    assert {(step, "done") for step in steps} <= done
    summary = json.loads((tmp_path / "run" / "summary.json").read_text())
    assert summary["on_slot"] == 1 and summary["grasps_by_n"] == {
        "1": {"attempts": 1, "successes": 1}
    }
    assert (tmp_path / "run" / "t0_shelf.png").exists()


def test_an_unknown_layout_or_another_scenes_is_refused() -> None:
    result = runner.invoke(app, ["run", "stock", "--layout", "nowhere"])
    assert result.exit_code == 2 and "no layout 'nowhere'" in result.output
    result = runner.invoke(app, ["run", "stock", "--scene", "store"])
    words = " ".join(result.output.replace("│", " ").split())
    assert result.exit_code == 2 and "is for scene 'store_stock', not 'store'" in words
