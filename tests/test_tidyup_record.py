"""The run record: events and items as JSON lines, PNGs, a report that embeds them."""

from __future__ import annotations

import json

import numpy as np

from services.task.record import RunRecord, TrialResult
from services.task.runner import TaskEvent
from services.tidyup.context import ObjectOutcome, Step
from services.tidyup.report import TidyupReport


def test_record_writes_lines_pictures_and_a_report(tmp_path) -> None:
    record = RunRecord(
        directory=tmp_path / "run", system="proposed", scene="home_tidyup", report=TidyupReport()
    )
    record.event(
        TaskEvent(
            item_index=0,
            step=Step.GRASP,
            phase="done",
            sim_time_s=3.0,
            wall_time_s=2.0,
            detail="15.0 s sim",
        )
    )
    mask = np.zeros((20, 30), bool)
    mask[5:15, 5:25] = True
    record.image("obj0_mask", mask)
    placed = ObjectOutcome(index=0, object_type="tomato_soup_can", placed=True, sim_s=61.0)
    skipped = ObjectOutcome(index=1, object_type="bowl", skipped_reason="no grasp: too wide")
    for o in (placed, skipped):
        record.item_done(o, {"knocked_over": []})
    scores = {
        "tomato_soup_can_0": {
            "type": "tomato_soup_can",
            "on_tray": True,
            "default_posture": True,
            "overlaps": [],
            "tilt_deg": 1.0,
            "success": True,
        },
        "bowl_1": {
            "type": "bowl",
            "on_tray": False,
            "default_posture": True,
            "overlaps": [],
            "tilt_deg": 0.0,
            "success": False,
        },
    }
    record.trial_done(
        TrialResult(
            trial=0,
            seed=0,
            outcomes=[placed, skipped],
            scores=scores,
            fell=[],
            sim_s=80.0,
            wall_s=82.0,
        )
    )
    record.close()
    run = tmp_path / "run"
    (event,) = [json.loads(line) for line in (run / "events.jsonl").read_text().splitlines()]
    assert event["step"] == "grasp" and event["phase"] == "done"
    assert len((run / "items.jsonl").read_text().splitlines()) == 2
    assert (run / "t0_obj0_mask.png").stat().st_size > 0
    report = (run / "report.md").read_text()
    assert "1 / 2 objects on the tray" in report
    assert "61.0 s (with adjustment -, without 61.0 s)" in report  # none adjusted: no NaN
    assert "![trial 0: obj0 mask](t0_obj0_mask.png)" in report
    assert "no grasp: too wide" in report and "not on the tray" in report
    summary = json.loads((run / "summary.json").read_text())
    assert summary["successes"] == 1 and summary["median_sim_s_per_object"] == 61.0
