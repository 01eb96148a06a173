"""`stowbot experiment markers` (the store paper's Table II and the chain's ablation), run small:
every card located at every stage from the rendered frames, the paper's chosen marker type
(6x6, 6 mm) within the issue's 3 mm and 2 deg at 600 mm and 40 deg, the tables readable at 80
columns, and the command's JSON."""

from __future__ import annotations

import io
import json

import pytest
from rich.console import Console
from typer.testing import CliRunner

from bench.markers import LABELS, STAGES, measure_markers
from cli.main import app
from cli.markers import ablation, table_ii

pytestmark = [pytest.mark.render, pytest.mark.slow]


@pytest.fixture(scope="module")
def figures():
    return measure_markers([0], frames=2)


def test_every_card_is_located_at_every_stage_and_the_chosen_type_within_target(figures) -> None:
    assert len(figures.errors) == len(LABELS) * len(STAGES)
    missing = [e for e in figures.errors if e.position_mm is None]
    assert not missing, missing
    chosen = figures.of("marker_card_6x6_6mm", STAGES[-1][0])[0]
    assert chosen.position_mm < 3.0 and chosen.angle_deg < 2.0, chosen
    assert 0.55 < figures.distance_m["marker_card_6x6_6mm"] < 0.65
    assert 35 < figures.angle_deg["marker_card_6x6_6mm"] < 45
    assert len(figures.detect_ms) == 2 and min(figures.detect_ms) > 0
    assert not figures.false_detections


def test_the_tables_read_at_80_columns(figures) -> None:
    out = io.StringIO()
    console = Console(file=out, width=80)
    console.print(table_ii(figures))
    console.print(ablation(figures))
    text = out.getvalue()
    assert "(ii) 6x6 6 mm" in text and "+ 2 sigma" in text and "16.8" in text
    assert all(len(line) <= 80 for line in text.splitlines())
    assert "…" not in text  # no header or cell cut short


def test_the_command_gives_its_figures_as_json() -> None:
    result = CliRunner().invoke(
        app, ["experiment", "markers", "--measurements", "1", "--frames", "1", "--json"]
    )
    assert result.exit_code == 0, result.output
    data = json.loads(result.stdout)
    assert data["paper_table_ii_mm"]["marker_card_6x6_6mm"] == pytest.approx(16.76)
    assert len(data["errors"]) == len(LABELS) * len(STAGES)
    # One frame: DBSCAN needs two sightings, so its stages say why they have no pose.
    dbscan = [e for e in data["errors"] if e["stage"] == "+ DBSCAN"]
    assert all(e["position_mm"] is None and "within 5 mm" in e["reason"] for e in dbscan)
