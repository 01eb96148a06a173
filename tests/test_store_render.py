"""`stowbot scene render store --camera wrist --look-at ...`: the wrist camera, aimed by the
arm's IK at the bottom tier's front, writes a 1440 x 1080 picture in which OpenCV finds the
products' ArUco markers."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import cv2
import pytest

from services.world.products import object_name, product_table
from services.world.spec import load_catalog, load_scene

REPO = Path(__file__).resolve().parents[1]
pytestmark = [pytest.mark.render, pytest.mark.slow]


def _render(tmp_path: Path, *args: str) -> subprocess.CompletedProcess:
    """``stowbot scene render store --camera wrist ARGS --out tmp/wrist.png``."""
    argv = ["scene", "render", "store", "--camera", "wrist", *args]
    return subprocess.run(
        [sys.executable, "-m", "cli", *argv, "--out", str(tmp_path / "wrist.png")],
        capture_output=True,
        text=True,
        timeout=280,
        cwd=REPO,
    )


def test_the_wrist_camera_aimed_at_the_shelf_shows_the_markers(tmp_path: Path) -> None:
    result = _render(tmp_path, "--look-at", "0.83,-0.05,0.45", "--standoff-m", "0.3")
    assert result.returncode == 0, result.stdout + result.stderr
    image = cv2.imread(str(tmp_path / "wrist.png"))
    assert image.shape == (1080, 1440, 3)
    detector = cv2.aruco.ArucoDetector(cv2.aruco.getPredefinedDictionary(cv2.aruco.DICT_6X6_250))
    corners, ids, _ = detector.detectMarkers(cv2.cvtColor(image, cv2.COLOR_BGR2GRAY))
    assert ids is not None and len(ids) >= 2, "no markers found in the wrist camera's view"
    # Each id found is one the product table prints on a product of the bottom tier (the sim
    # draws the table's markers: what perception reads the offsets from).
    table = product_table(load_scene("store"), load_catalog().objects).by_marker()
    scene = {object_name(o, i): o for i, o in enumerate(load_scene("store").objects)}
    for marker_id in ids.ravel().tolist():
        product, _ = table["DICT_6X6_250", marker_id]
        assert scene[product.name].support == "shelf:0", (marker_id, product.name)


def test_aiming_at_a_point_out_of_reach_or_a_malformed_one_is_refused(tmp_path: Path) -> None:
    """The command stops before it renders, saying why."""
    far = _render(tmp_path, "--look-at", "5,5,0.5")
    assert far.returncode == 2 and "cannot aim" in far.stdout + far.stderr
    bad = _render(tmp_path, "--look-at", "1,2")
    assert bad.returncode == 2 and "three numbers" in bad.stdout + bad.stderr
