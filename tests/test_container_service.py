"""The perception service's ``container`` query on the stock scene: the container camera's
rendered frame gives its 27 rice balls counted per column (nine of each type, ordered along
the column, each within a few mm of where the simulator has it); a bad request is refused;
and ``stowbot experiment container``, run small, scores its frames against the truth and prints
its table at 80 columns."""

from __future__ import annotations

import json
from pathlib import Path

import msgspec
import numpy as np
import pytest
from conftest import running_sim
from typer.testing import CliRunner

from bench.container import TARGET_IOU, measure_container
from cli.main import app
from services.bus import keys
from services.bus.rpc import RpcError, call, call_raw
from services.perception.container_layout import container_layout
from services.perception.messages import ContainerReply, ContainerRequest
from services.perception.service import PerceptionService
from services.world.spec import load_scene

pytestmark = [pytest.mark.render, pytest.mark.slow]


def test_the_container_camera_counts_nine_rice_balls_per_column() -> None:
    spec = load_scene("store_stock")
    layout = container_layout(spec)
    placed = {
        t: sorted(o.pose.x_m for o in spec.objects if o.type == t)
        for t in {c.type for c in layout.columns}
    }
    with running_sim("store_stock", PerceptionService) as (_, session):
        key = keys.perception("container")
        reply = call(session, key, ContainerRequest(layout=layout), ContainerReply, 300)
        bad = msgspec.to_builtins(ContainerRequest(layout=layout))
        bad["layout"]["columns"][0]["baseline_m"] = 0.5
        with pytest.raises(RpcError) as info:
            call_raw(session, key, msgspec.msgpack.encode(bad), ContainerReply, 30)
    assert info.value.code == "bad_request" and "outside the container" in info.value.message
    assert [c.type for c in reply.columns] == [c.type for c in layout.columns]
    assert [len(c.items) for c in reply.columns] == [9, 9, 9] and not reply.left_out
    assert reply.floor_height_m == pytest.approx(0.41, abs=0.003)
    cx, cy = layout.container.centre_xy_m
    for column, spec_column in zip(reply.columns, layout.columns, strict=True):
        # The scene's places (jittered by up to 3 mm), in order along the column.
        got = np.array([i.centre_m[:2] for i in column.items])
        want = np.c_[np.array(placed[column.type]) + cx, np.full(9, cy + spec_column.baseline_m)]
        assert np.abs(got - want).max() < 0.008
        assert [len(g.items) for g in column.groups] == [1, 2, 3]
        for item in column.items:
            assert 0.030 < item.width_m < 0.040 and 0.08 < item.height_m < 0.10
    labels = reply.labels.numpy()
    assert labels.shape == (480, 640) and len(np.unique(labels)) == 28


def test_the_experiment_scores_its_frames_and_prints_its_table() -> None:
    figures, _ = measure_container([0], max_frames=3)
    assert len(figures.frames) == 3 and figures.frames_ok() == 3
    assert figures.ious().min() >= TARGET_IOU
    assert sum(f.score.overturned_left_out for f in figures.frames[1:]) == 2  # knocked over
    runner = CliRunner()
    result = runner.invoke(
        app, ["experiment", "container", "--seeds", "1", "--frames", "2"], env={"COLUMNS": "80"}
    )
    assert result.exit_code == 0, result.output
    assert "right count and type per column" in result.output and "mask IoU" in result.output
    assert all(len(line) <= 80 for line in result.output.splitlines())
    as_json = runner.invoke(
        app, ["experiment", "container", "--seeds", "1", "--frames", "1", "--json"]
    )
    assert as_json.exit_code == 0, as_json.output
    data = json.loads(as_json.stdout)
    assert data["frames"] == 1 and data["frames_ok"] == 1 and data["items_found"] == 27


def test_through_a_calibration_the_frames_are_scored_before_and_after_its_correction(
    tmp_path,
) -> None:
    """The shipped calibration (its camera pose a few mm and tenths of a degree off the
    installed one) and its oblique correction: every frame scored both ways; a correction
    that shifts points 8 % of their distance outwards (12 mm at 0.15 m) makes the far items'
    error grow."""
    from services.calibration.file import dump_calibration, load_calibration

    cal = load_calibration(Path(__file__).parents[1] / "calibration" / "container_top.yaml")
    figures, _ = measure_container([0], max_frames=1, calibration=cal)
    (frame,) = figures.frames
    assert frame.score.columns_ok and frame.corrected is not None
    raw = np.array([e.xy_mm for e in frame.score.items])
    fixed = np.array([e.xy_mm for e in frame.corrected.items])
    assert len(raw) == len(fixed) == 27 and np.median(raw) < 4.0
    area = cal.areas["container"]
    bad = msgspec.structs.replace(
        area, oblique=msgspec.structs.replace(area.oblique, coefficients=[0.08])
    )
    worse, _ = measure_container(
        [0], max_frames=1, calibration=msgspec.structs.replace(cal, areas={"container": bad})
    )
    far = [i for i, e in enumerate(worse.frames[0].corrected.items) if e.off_axis_m > 0.15]
    assert far and all(worse.frames[0].corrected.items[i].xy_mm > 5.0 for i in far)
    path = tmp_path / "cal.yaml"
    path.write_text(dump_calibration(cal))
    result = CliRunner().invoke(
        app,
        ["experiment", "container", "--seeds", "1", "--frames", "1", "--calibration", str(path)],
        env={"COLUMNS": "80"},
    )
    assert result.exit_code == 0, result.output
    assert "after the oblique correction" in result.output and "corrected" in result.output
    assert all(len(line) <= 80 for line in result.output.splitlines())
