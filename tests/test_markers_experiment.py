"""`stowbot experiment markers` (the store paper's Table II and the chain's ablation), run small:
every card located at every stage from the rendered frames, the paper's chosen marker type
(6x6, 6 mm) within the issue's 3 mm at 600 mm and 40 deg, and the tables readable at 80
columns."""

from __future__ import annotations

import json

import pytest
from typer.testing import CliRunner

from bench.markers import LABELS, STAGES, measure_markers
from cli.main import app

pytestmark = [pytest.mark.render, pytest.mark.slow]


def test_every_card_is_located_at_every_stage_and_the_chosen_type_within_3_mm() -> None:
    figures = measure_markers([0], frames=2)
    assert len(figures.errors) == len(LABELS) * len(STAGES)
    missing = [e for e in figures.errors if e.position_mm is None]
    assert not missing, missing
    chosen = figures.of("marker_card_6x6_6mm", STAGES[-1][0])[0]
    assert chosen.position_mm < 3.0 and chosen.angle_deg < 2.0, chosen
    assert 0.55 < figures.distance_m["marker_card_6x6_6mm"] < 0.65
    assert 35 < figures.angle_deg["marker_card_6x6_6mm"] < 45
    assert len(figures.detect_ms) == 2 and min(figures.detect_ms) > 0


def test_the_experiment_prints_its_tables_and_json() -> None:
    runner = CliRunner()
    result = runner.invoke(
        app,
        ["experiment", "markers", "--measurements", "1", "--frames", "1"],
        env={"COLUMNS": "80"},
    )
    assert result.exit_code == 0, result.output
    assert "Table II" in result.output and "(ii) 6x6 6 mm" in result.output
    assert "+ 2 sigma" in result.output and "fps" in result.output
    assert all(len(line) <= 80 for line in result.output.splitlines())
    as_json = runner.invoke(
        app, ["experiment", "markers", "--measurements", "1", "--frames", "1", "--json"]
    )
    assert as_json.exit_code == 0, as_json.output
    data = json.loads(as_json.stdout)
    assert data["paper_table_ii_mm"]["marker_card_6x6_6mm"] == pytest.approx(16.76)
    assert len(data["errors"]) == len(LABELS) * len(STAGES)
