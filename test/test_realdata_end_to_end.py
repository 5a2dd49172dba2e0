"""Other labs' recordings end to end, as a new user runs them: `muppet3d import`, then `eval`.

The figures checked are the ones the report gives a lab: one identity, the
inconsistent camera named, reprojection per camera, distance to the 3D of the
recording's own tool (Anipose, DeepFly3D).
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from realdata import REALDATA

from muppet3d_ros.cli import main


def _import_and_eval(tmp: Path, session: str, skeleton: str | None, reference: Path, *extra: str):
    """``import`` then ``eval``; with ``skeleton`` None both find it from the keypoint names."""
    bag = tmp / "session.bag"
    chosen = ["--skeleton", skeleton] if skeleton else []
    imported = ["import", str(REALDATA / session), "--out", str(bag), "--no-images", *chosen]
    assert main([*imported, *extra]) == 0
    out = tmp / "eval"
    args = ["eval", str(bag), "--source", "detections", *chosen]
    assert main([*args, "--reference", str(reference), "--out", str(out)]) == 0
    return json.loads((out / "metrics.json").read_text())


@pytest.fixture(scope="module")
def mouse(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("mouse")
    # As a new user runs it: no --skeleton, the labels' node names choose it.
    return _import_and_eval(tmp, "mouse-4cam", None, REALDATA / "mouse-4cam" / "points3d.h5")


def test_mouse_is_one_identity_over_all_frames_with_15_keypoints(mouse):
    assert mouse["skeleton"] == "mouse"
    assert mouse["frame_sets"] == 120
    assert mouse["identities"]["count"] == 1
    assert mouse["identities"]["frame_sets_per_identity"]["max"] == 120
    assert len(mouse["views_per_keypoint"]["per_keypoint"]) == 15


def test_mouse_side_camera_is_named_inconsistent_and_left_out(mouse):
    cams = mouse["camera_consistency"]["cameras"]
    assert [c for c, h in cams.items() if h["flagged"]] == ["side"]
    assert cams["side"]["weight"] == 0.0
    per_camera = mouse["reprojection_error_px_per_camera"]
    # The three consistent cameras triangulated alone reproject at 7.1 / 2.6 / 3.3 px
    # (plain DLT); the fused 3D trades the back camera's low-confidence labels
    # for the other two.
    assert per_camera["back"]["median"] < 9.0
    assert per_camera["mid"]["median"] < 2.6
    assert per_camera["top"]["median"] < 3.3
    assert per_camera["side"]["median"] > 50.0


def test_mouse_lands_near_anipose_and_keeps_its_bones(mouse):
    distance = mouse["reference"]["overall_m"]
    assert distance["median"] < 0.005
    spread = [b["relative_iqr"] for b in mouse["bone_length"].values()]
    assert max(spread) < 0.25


def test_fly_is_one_identity_reprojecting_as_well_as_deepfly3d(tmp_path):
    ref = REALDATA / "fly-7cam" / "reference_df3d" / "df3d_result.pkl"
    fly = _import_and_eval(tmp_path, "fly-7cam", "fly", ref, "--fps", "100")
    assert fly["identities"]["count"] == 1
    assert fly["frame_sets"] >= 13  # of 15: the first two captures come before the period
    per_camera = fly["reprojection_error_px_per_camera"]
    seen = {c: v["median"] for c, v in per_camera.items() if v.get("n")}
    assert len(seen) == 6  # camera_3 has no 2D points
    # DeepFly3D's own 3D reprojects at 2.8-3.5 px median per camera.
    assert max(seen.values()) < 3.5
    assert fly["reference"]["overall_m"]["median"] < 5e-5
