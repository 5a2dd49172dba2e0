"""muppet3d eval on real detections without ground truth: sleap-anipose's mouse on 4 cameras.

The bag is what ``muppet3d import`` makes of the minimal session's SLEAP labels
(:mod:`realdata_bags`). The session's calibration gives the side and top
cameras the same extrinsics, so one of them cannot be right: the report must
show it, not average it away.
"""

from __future__ import annotations

import json
import subprocess
import sys
from types import SimpleNamespace

import numpy as np
import pandas as pd
import pytest
from realdata_bags import MOUSE, MOUSE_CAMERAS, REALDATA, mouse_bag

from muppet3d_ros.core.keypoints import PIGEON, load_skeleton
from muppet3d_ros.eval.no_truth import bone_lengths, camera_consistency, write_report
from muppet3d_ros.eval.reference3d import ReferenceFileError, load_reference

SKELETON = load_skeleton("mouse")
FLY = load_skeleton("fly")
DF3D = REALDATA / "fly-7cam" / "reference_df3d" / "df3d_result.pkl"


def _eval(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "muppet3d_ros.cli", "eval", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.fixture(scope="module")
def bag(tmp_path_factory):
    path = tmp_path_factory.mktemp("mouse") / "bag"
    mouse_bag(path)
    return path


def test_report_of_the_mouse_names_its_identity_errors_bones_and_reference(bag, tmp_path):
    out = tmp_path / "out"
    run = _eval(
        str(bag),
        "--source",
        "detections",
        "--skeleton",
        "mouse",
        "--out",
        str(out),
        "--reference",
        str(MOUSE / "points3d.h5"),
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "distance to the reference" in run.stdout
    assert "cameras flagged as inconsistent: side" in run.stdout
    m = json.loads((out / "metrics.json").read_text())
    assert m["skeleton"] == "mouse"
    # One mouse, one identity, over the 120 frames.
    assert m["identities"]["count"] == 1 and m["frame_sets"] == 120
    (only,) = m["identities"]["per_identity"].values()
    assert only["frame_sets"] == 120
    # Every camera gets its own figure; the good ones land within a few pixels and
    # at least one of the two cameras sharing extrinsics lands far off.
    cams = m["reprojection_error_px_per_camera"]
    assert set(cams) == set(MOUSE_CAMERAS) and all(v["n"] > 100 for v in cams.values())
    assert cams["mid"]["median"] < 5 and cams["mid"]["p90"] < 10
    assert max(cams["side"]["median"], cams["top"]["median"]) > 30
    # The fusion's own check names the camera that does not fit.
    checked = m["camera_consistency"]["cameras"]
    assert [c for c, h in checked.items() if h["flagged"]] == ["side"]
    assert checked["side"]["error_px"] > 30 and checked["mid"]["error_px"] < 20
    # Each edge of the skeleton, its length stable within a few millimetres.
    bones = m["bone_length"]
    assert len(bones) == len(SKELETON.edges)
    head_nose = bones["Head-Nose"]
    assert head_nose["n"] > 100 and 0.01 < head_nose["median_m"] < 0.04
    assert head_nose["iqr_m"] < 0.01
    # Anipose triangulated the same labels with the same calibration (mm): close to ours.
    ref = m["reference"]
    assert ref["reference_frames"] == 120 and ref["frame_sets_on_reference"] == 120
    assert ref["overall_m"]["median"] < 0.01 and ref["overall_m"]["missed"] == 0
    assert set(ref["per_keypoint_m"]) == set(SKELETON.keypoints)
    report = (out / "report.md").read_text()
    for section in ("## Identities", "## Reprojection error per camera", "## Camera consistency"):
        assert section in report
    assert "## Bone lengths over the run" in report and "## Against the reference 3D" in report
    # Rows numbered by the recording's frames (the video's), one per frame and keypoint.
    tracks = pd.read_csv(out / "tracks3d.csv")
    assert sorted(set(tracks["frame"])) == list(range(120))
    assert set(tracks["keypoint"]) == set(SKELETON.keypoints) and len(tracks) == 120 * 15


def test_the_pigeon_skeleton_on_mouse_detections_stops_with_the_fix(bag, tmp_path):
    run = _eval(
        str(bag), "--source", "detections", "--skeleton", "pigeon", "--out", str(tmp_path / "out")
    )
    assert run.returncode == 2
    assert "not a permutation of skeleton 'pigeon'" in run.stderr and "--skeleton" in run.stderr


def test_references_are_read_in_metres_and_must_fit_the_skeleton(tmp_path):
    anipose = load_reference(MOUSE / "points3d.h5", SKELETON)
    assert anipose.points.shape == (120, 1, 15, 3)
    # The mouse lies about half a metre from the calibration's origin (its unit is mm).
    assert 0.3 < np.nanmedian(np.linalg.norm(anipose.points, axis=-1)) < 0.8
    fly = load_reference(DF3D, FLY)
    assert fly.points.shape == (15, 1, 38, 3) and np.nanmax(np.abs(fly.points)) < 0.01
    with pytest.raises(ReferenceFileError, match="15 keypoints per animal but skeleton 'pigeon'"):
        load_reference(MOUSE / "points3d.h5", PIGEON)
    with pytest.raises(ReferenceFileError, match="DeepFly3D predicts 38 points"):
        load_reference(DF3D, SKELETON)
    with pytest.raises(ReferenceFileError, match="unknown format"):
        load_reference(MOUSE / "calibration.toml", SKELETON)
    broken = tmp_path / "broken.h5"
    broken.write_bytes(b"not hdf5")
    with pytest.raises(ReferenceFileError, match="could not be read"):
        load_reference(broken, SKELETON)


def _output(kp: np.ndarray, views: np.ndarray, health=None) -> SimpleNamespace:
    return SimpleNamespace(keypoints=kp, num_views=views, camera_health=health)


def test_bone_lengths_count_only_triangulated_ends_and_give_median_and_iqr() -> None:
    nose = SKELETON.index["Nose"]  # Head, its edge's other end, stays at the origin
    outs = []
    for length in (0.020, 0.021, 0.022, 0.023, 0.5):
        kp = np.zeros((1, SKELETON.num_keypoints, 3))
        kp[0, nose, 0] = length
        views = np.full((1, SKELETON.num_keypoints), 2)
        if length == 0.5:
            views[0, nose] = 0  # a prediction, not a measurement: left out
        outs.append(_output(kp, views))
    bone = bone_lengths(outs, SKELETON)["Head-Nose"]
    assert bone["n"] == 4
    assert bone["median_m"] == pytest.approx(0.0215)
    assert bone["iqr_m"] == pytest.approx(0.0015)


def test_camera_consistency_section_names_the_flagged_camera(tmp_path) -> None:
    good = {"error_px": 1.2, "frames": 40, "flagged": False, "reason": "agrees"}
    bad = {"error_px": 88.0, "frames": 40, "flagged": True, "reason": "lands 88 px off"}
    empty = np.zeros((0, SKELETON.num_keypoints, 3))
    outs = [
        _output(empty, np.zeros((0, 15)), None),
        _output(empty, np.zeros((0, 15)), {"mid": good, "top": {**bad, "flagged": False}}),
        _output(empty, np.zeros((0, 15)), {"mid": good, "top": bad}),
    ]
    found = camera_consistency(outs)
    assert found["frame_sets"] == 2 and found["flagged_frame_sets"] == {"mid": 0, "top": 1}
    assert found["cameras"]["top"]["flagged"]
    assert camera_consistency(outs[:1]) is None
    summary = _minimal_summary(found)
    write_report(tmp_path, summary, {"input": "bag"})
    report = (tmp_path / "report.md").read_text()
    assert "**Flagged: top**" in report and "lands 88 px off" in report
    assert json.loads((tmp_path / "metrics.json").read_text())["camera_consistency"]["cameras"]


def _minimal_summary(consistency) -> dict:
    none = {"n": 0, "median": None, "p90": None, "p99": None, "max": None}
    return {
        "scores": "left out",
        "skeleton": "mouse",
        "world": "up unknown, floor unknown (unknown)",
        "frame_sets": 3,
        "duration_s": 0.1,
        "identities": {
            "count": 0,
            "table_events": 0,
            "animals_per_frame_set": none,
            "frame_sets_per_identity": none,
            "per_identity": {},
        },
        "views_per_keypoint": {"histogram": {}, "per_keypoint": {}},
        "reprojection_error_px": none,
        "reprojection_error_px_per_camera": {},
        "bone_length": {},
        "camera_consistency": consistency,
        "tracks2d": {},
    }
