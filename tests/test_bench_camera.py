"""``stowbot bench camera`` in small: one frame per camera row at a tenth of each camera's size,
a few physics steps; every row comes out timed, and the tables print at 80 columns."""

from __future__ import annotations

import pytest
from rich.console import Console

from bench.camera import CAPTURE_ROWS, measure_camera
from cli.bench.camera import cameras_table, noise_table, physics_table


@pytest.mark.render
@pytest.mark.isolated  # builds, renders and drops the store world in its process
def test_the_camera_bench_times_each_camera_and_the_physics() -> None:
    ticks: list[int] = []
    figures = measure_camera(frames=1, scale=0.1, sim_s=0.05, done=lambda: ticks.append(1))
    assert len(ticks) == 2 + CAPTURE_ROWS and len(figures.cameras) == CAPTURE_ROWS
    assert [c.noise for c in figures.cameras if c.camera == "wrist"] == [
        "none",
        "shot+read",
        "shot+read + blur",
    ]
    assert {(c.camera, c.width, c.height) for c in figures.cameras} == {
        ("wrist", 144, 108),
        ("container_top", 64, 48),
        ("head", 64, 48),
    }
    assert all(len(c.frame_s) == 1 and c.median_s > 0 for c in figures.cameras)
    assert [(n.camera, n.what) for n in figures.noise] == [
        ("wrist", "shot+read"),
        ("wrist", "blur 10 px + shot+read"),
        ("container_top", "shot+read"),
        ("container_top", "depth"),
    ]
    assert [p.arm for p in figures.physics] == ["standing", "moving"]
    assert all(p.sim_s == pytest.approx(0.05) and p.realtime_factor > 0 for p in figures.physics)
    assert 0 < figures.streaming_realtime_factor("moving")
    console = Console(record=True, width=80)
    console.print(cameras_table(figures))
    console.print(noise_table(figures))
    console.print(physics_table(figures))
    text = console.export_text()
    assert "~27 fps" in text and "x real time" in text
    assert all(len(line) <= 80 for line in text.splitlines())
