"""Intrinsics from camera_info for cameras whose calibration file gives only their pose."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from sensor_msgs.msg import CameraInfo

from muppet3d_ros.core.calibration import (
    CalibrationError,
    load_calibration,
    load_partial_calibration,
    save_calibration,
)
from muppet3d_ros.core.calibration_health import calibration_problems

EXAMPLE = "config/calibration_example.yaml"


def _pose_only_file(tmp_path, names):
    doc = yaml.safe_load(Path(EXAMPLE).read_text())
    for entry in doc["cameras"]:
        if entry["name"] in names:
            for key in ("K", "dist", "width", "height"):
                entry.pop(key)
    path = tmp_path / "rig.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


def _info(cam, model="plumb_bob", frame="driver_frame"):
    msg = CameraInfo(width=cam.width, height=cam.height, distortion_model=model)
    msg.k = (cam.K * 1.01).ravel().tolist()  # 1 % off, so the info's values are seen
    msg.k[8] = 1.0
    msg.d = cam.dist[:5].tolist()
    msg.header.frame_id = frame
    return msg


def test_pose_only_cameras_take_their_intrinsics_from_camera_info(tmp_path):
    full = load_calibration(EXAMPLE)
    partial = load_partial_calibration(_pose_only_file(tmp_path, {"cam1", "cam2"}))
    assert sorted(partial.poses) == ["cam1", "cam2"]
    assert [c.name for c in partial.cameras] == ["cam0", "cam3"]
    with pytest.raises(CalibrationError, match="no intrinsics yet"):
        partial.complete({"cam1": _info(full["cam1"])})
    rig = partial.complete({n: _info(full[n]) for n in ("cam1", "cam2")})
    assert rig.names == full.names
    np.testing.assert_allclose(rig["cam1"].K[0, 0], full["cam1"].K[0, 0] * 1.01)
    np.testing.assert_array_equal(rig["cam0"].K, full["cam0"].K)
    for name in full.names:
        np.testing.assert_allclose(rig[name].R, full[name].R, atol=1e-12)
        np.testing.assert_allclose(rig[name].t, full[name].t, atol=1e-12)
    assert rig["cam1"].frame_id == "driver_frame"
    assert rig["cam0"].frame_id == "cam0_optical_frame"


def test_fisheye_camera_info_and_strict_loading_say_what_to_do(tmp_path):
    full = load_calibration(EXAMPLE)
    path = _pose_only_file(tmp_path, {"cam1"})
    with pytest.raises(CalibrationError, match="'equidistant'"):
        load_partial_calibration(path).complete({"cam1": _info(full["cam1"], "equidistant")})
    with pytest.raises(CalibrationError, match="camera_info"):
        load_calibration(path)
    # Other formats always carry intrinsics and come back complete.
    assert load_partial_calibration(EXAMPLE).poses == {}


def test_plausibility_flags_wrong_units_and_focal_lengths(tmp_path):
    rig = load_calibration(EXAMPLE)
    assert calibration_problems(rig) == []
    # An Anipose file in metres without [metadata] unit_scale is read as millimetres.
    save_calibration(rig, tmp_path / "m.toml", unit_scale=1.0)
    text = (tmp_path / "m.toml").read_text().split("[metadata]")[0]
    (tmp_path / "m.toml").write_text(text)
    kinds = [p.kind for p in calibration_problems(load_calibration(tmp_path / "m.toml"))]
    assert kinds == ["unit"]
    assert calibration_problems(load_calibration(tmp_path / "m.toml", unit_scale=1.0)) == []
    rig["cam2"].K[0, 0] = 8.0  # a focal length in millimetres
    rig["cam3"].K[0, 2] = 2500.0  # K of a larger image
    problems = calibration_problems(rig)
    assert [(p.kind, p.cameras) for p in problems] == [
        ("intrinsics", ("cam2",)),
        ("intrinsics", ("cam3",)),
    ]
    assert "'cam2': focal length fx = 8 px" in problems[0].text
    assert "'cam3': principal point" in problems[1].text


def test_complete_files_need_no_camera_info():
    rig = load_partial_calibration(EXAMPLE).complete({})
    assert rig.names == load_calibration(EXAMPLE).names
