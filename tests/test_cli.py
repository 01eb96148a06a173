"""The operator CLI end to end: scene commands, clear config errors, `up` + `status`."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import cv2
import pytest
from typer.testing import CliRunner

from cli.main import app
from services.bus.config import free_tcp_endpoint

runner = CliRunner()


def test_version() -> None:
    result = runner.invoke(app, ["--version"])
    assert result.exit_code == 0
    assert result.stdout.startswith("stowbot ")


def test_scene_list_shows_shipped_scenes() -> None:
    result = runner.invoke(app, ["scene", "list"])
    assert result.exit_code == 0, result.output
    assert "home_tidyup" in result.stdout and "store" in result.stdout


def test_scene_show_lists_objects_and_sensors() -> None:
    result = runner.invoke(app, ["scene", "show", "home_tidyup"], terminal_width=200)
    assert result.exit_code == 0, result.output
    for word in ("coffee_can", "cracker_box", "head", "2D LiDAR", "tray_37x29"):
        assert word in result.stdout


def test_broken_scene_yaml_is_a_clear_error(tmp_path) -> None:
    path = tmp_path / "bad.yaml"
    path.write_text(
        textwrap.dedent("""
        name: bad
        robot:
          cameras:
            - {name: head, width: lots}
        """)
    )
    for command in (
        ["scene", "show", str(path)],
        ["scene", "render", str(path)],
        ["up", "--scene", str(path)],
    ):
        result = runner.invoke(app, command, terminal_width=300)
        assert result.exit_code == 2, (command, result.output)
        assert f"{path}:5" in result.output and "robot.cameras[0].width" in result.output


def test_render_unknown_camera_names_the_cameras() -> None:
    result = runner.invoke(app, ["scene", "render", "home_tidyup", "--camera", "nope"])
    assert result.exit_code == 2
    assert "head" in result.output


@pytest.mark.render
def test_scene_render_writes_rgb_and_depth_pngs(tmp_path) -> None:
    out = tmp_path / "frame.png"
    result = runner.invoke(
        app,
        ["scene", "render", "home_tidyup", "--camera", "head", "--out", str(out), "--width", "320"],
    )
    assert result.exit_code == 0, result.output
    rgb = cv2.imread(str(out))
    depth = cv2.imread(str(tmp_path / "frame_depth.png"))
    assert rgb.shape == (240, 320, 3) and depth.shape == (240, 320, 3)
    # The floor is a flat grey; the five coloured objects must show up as saturated pixels.
    saturation = cv2.cvtColor(rgb, cv2.COLOR_BGR2HSV)[..., 1]
    assert (saturation > 120).sum() > 500


def _stowbot(*args: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "cli", *args], capture_output=True, text=True, **kw
    )


def _up(endpoint: str, log_dir, env: dict, duration_s: float) -> subprocess.Popen:
    """`stowbot up` as a child process (its output piped), stopping by itself."""
    return subprocess.Popen(
        [
            sys.executable,
            "-m",
            "cli",
            "up",
            "--listen",
            endpoint,
            "--log-dir",
            str(log_dir),
            "--duration-s",
            str(duration_s),
            "--realtime-factor",
            "0",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=env,
    )


PROCESSES = ("router", "sim", "perception", "packing", "arm", "posture")
EXPECTED = (*PROCESSES, "camera-head", "lidar-base")  # the sim host runs the sensor services


@pytest.mark.render
@pytest.mark.slow
def test_up_runs_processes_that_status_sees(tmp_path) -> None:
    endpoint, env = free_tcp_endpoint(), {**os.environ, "COLUMNS": "200"}
    up = _up(endpoint, tmp_path, env, duration_s=60)
    try:
        deadline = time.monotonic() + 60
        seen = ""
        while time.monotonic() < deadline:
            status = _stowbot("status", "--connect", endpoint, "--timeout-s", "3", env=env)
            seen = status.stdout
            if status.returncode == 0 and all(s in seen for s in EXPECTED):
                break
            time.sleep(1.0)
        assert all(s in seen for s in EXPECTED), seen
    finally:
        up.send_signal(2)  # Ctrl-C
        out, _ = up.communicate(timeout=90)
    assert up.returncode == 0, out
    for name in PROCESSES:
        assert f"{name}: exit code 0" in out


@pytest.mark.render
@pytest.mark.slow
def test_up_restarts_a_killed_service_and_says_so(tmp_path) -> None:
    """kill -9 of a service under `stowbot up`: it is started again (a new pid, alive on
    the bus), `up` says so, and Ctrl-C still stops everything cleanly."""
    import signal

    endpoint, env = free_tcp_endpoint(), {**os.environ, "COLUMNS": "200"}
    up = _up(endpoint, tmp_path, env, duration_s=90)

    def packing_pid() -> int | None:
        want = ["-m", "services.packing", "--connect", endpoint]
        for proc in Path("/proc").iterdir():
            try:
                argv = (proc / "cmdline").read_bytes().decode().split("\0")
            except (OSError, ValueError):
                continue
            if argv[1:5] == want:
                return int(proc.name)
        return None

    def on_bus() -> dict[str, int]:
        """Service -> pid, from `stowbot status --json`."""
        out = _stowbot("status", "--connect", endpoint, "--timeout-s", "3", "--json", env=env)
        try:
            return {row["service"]: row.get("pid") for row in json.loads(out.stdout)}
        except ValueError:
            return {}

    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not ("packing" in on_bus() and packing_pid()):
            time.sleep(1.0)
        first = packing_pid()
        assert first is not None, "packing never came up"
        os.kill(first, signal.SIGKILL)
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and packing_pid() in (None, first):
            time.sleep(0.5)
        second = packing_pid()
        assert second not in (None, first), "packing was not started again"
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and on_bus().get("packing") != second:
            time.sleep(1.0)
        assert on_bus().get("packing") == second  # the new process, on the bus
    finally:
        up.send_signal(2)  # Ctrl-C
        out, _ = up.communicate(timeout=90)
    assert "packing exited with code -9; restarting in 1 s" in out, out
    assert "packing restarted" in out and up.returncode == 0, out
    assert "packing: exit code 0" in out


@pytest.mark.render
def test_pack_plans_a_detected_object_onto_the_perceived_tray(tmp_path) -> None:
    out = tmp_path / "plan.png"
    result = runner.invoke(
        app, ["pack", "--width", "320", "--object", "1", "--out", str(out)], terminal_width=200
    )
    assert result.exit_code == 0, result.output
    assert "tray frame" in result.stdout and "world" in result.stdout
    image = cv2.imread(str(out))
    assert image is not None and image.shape[1] > image.shape[0]
