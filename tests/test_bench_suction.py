"""``stowbot bench suction`` on one catalog product: the lunch box (0.45 kg, a rigid lid) is
carried with the pad centred and left on the table 20 mm off (the peel moment), and the tables
come out with the paper's figure beside ours and a difference said as one."""

from __future__ import annotations

import json

import pytest
from rich.console import Console

from bench.suction import MOVE_M, Scatter, marker_picks, offset_trials, pick, setup_product
from cli.bench.suction import figures_json, offsets_table, picks_table, verdicts
from services.sim.suction import VacuumState

pytestmark = pytest.mark.isolated  # each builds and drops SAPIEN scenes in its process


def test_the_lunch_box_is_held_centred_and_left_20_mm_off_then_the_tables_print() -> None:
    centred, off = offset_trials(["lunch_box"], (0.0, 20.0))
    assert centred.held and centred.reading.state is VacuumState.SEALED
    assert off.reading.state is VacuumState.SEALED  # it seals, then cannot carry the moment
    assert not off.held and not off.lifted and off.why == "pull > seal"

    scatter = Scatter(seed=3)
    (count,) = marker_picks(["lunch_box"], picks=1, scatter=scatter)
    assert count.picks == 1 and count.paper == 8

    console = Console(record=True, width=80)
    console.print(offsets_table([centred, off]))
    console.print(picks_table([count], scatter))
    for line in verdicts([count], scatter, 1):
        console.print(line)
    text = console.export_text()
    assert all(len(line) <= 80 for line in text.splitlines())
    assert "held" in text and "pull > seal" in text and "8/10" in text
    assert "DIFFERS" in text and "they differ" in text  # 0/1 or 1/1 against 8/10
    rows = json.loads(json.dumps(figures_json([centred, off], [count], scatter, 1)))
    assert [r["held"] for r in rows["offsets"]] == [True, False]
    assert rows["picks"][0]["paper_held"] == 8


def test_a_centred_pick_carries_the_box_the_whole_way() -> None:
    c = pick(setup_product("coleslaw"))
    assert c.carried() and abs(c.body.pose.p[0] - MOVE_M) < 0.005
