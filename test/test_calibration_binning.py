"""camera_info's binning and roi: the rig's camera is the one that took the binned roi image."""

from __future__ import annotations

import numpy as np
import pytest
from sensor_msgs.msg import CameraInfo, RegionOfInterest

from muppet3d_ros.core.calibration import (
    CalibrationError,
    load_calibration,
    load_partial_calibration,
    rig_from_camera_infos,
)

EXAMPLE = "config/calibration_example.yaml"


def _info(cam, binning=(0, 0), roi=(0, 0, 0, 0)):
    msg = CameraInfo(width=cam.width, height=cam.height, distortion_model="plumb_bob")
    msg.k = cam.K.ravel().tolist()
    msg.d = cam.dist[:5].tolist()
    msg.binning_x, msg.binning_y = binning
    x, y, w, h = roi
    msg.roi = RegionOfInterest(x_offset=x, y_offset=y, width=w, height=h)
    return msg


def _points(cam, rng):
    """World points in front of ``cam``, spread over its image."""
    xy = rng.uniform(-0.4, 0.4, (200, 2))
    z = rng.uniform(1.5, 3.0, (200, 1))
    return (np.hstack([xy * z, z]) - cam.t) @ cam.R


@pytest.mark.parametrize(
    ("binning", "roi"),
    [((2, 2), (0, 0, 0, 0)), ((1, 1), (128, 64, 640, 480)), ((2, 4), (100, 40, 801, 603))],
)
def test_binned_roi_images_see_the_full_frames_pixels_shifted_and_scaled(binning, roi):
    full = load_calibration(EXAMPLE)
    cam = full[full.names[0]]
    ext = {cam.name: {"R": cam.R, "t": cam.t}}
    got = rig_from_camera_infos({cam.name: _info(cam, binning, roi)}, ext)[cam.name]
    bx, by = binning
    x0, y0, w, h = roi
    w, h = (w or cam.width), (h or cam.height)
    assert (got.width, got.height) == (w // bx, h // by)
    pts = _points(cam, np.random.default_rng(0))
    expected = (cam.project(pts) - [x0, y0]) / [bx, by]
    np.testing.assert_allclose(got.project(pts), expected, atol=1e-9)
    np.testing.assert_array_equal(got.dist, cam.dist)


def test_no_binning_and_a_full_roi_leave_the_camera_as_calibrated():
    full = load_calibration(EXAMPLE)
    cam = full[full.names[0]]
    ext = {cam.name: {"R": cam.R, "t": cam.t}}
    for info in (_info(cam), _info(cam, (1, 1), (0, 0, cam.width, cam.height))):
        got = rig_from_camera_infos({cam.name: info}, ext)[cam.name]
        np.testing.assert_array_equal(got.K, cam.K)
        assert (got.width, got.height) == (cam.width, cam.height)


def test_pose_only_camera_completed_from_a_binned_camera_info(tmp_path):
    full = load_calibration(EXAMPLE)
    cam = full[full.names[1]]
    (tmp_path / "rig.yaml").write_text(
        f"cameras:\n  - name: {cam.name}\n    R: {cam.R.tolist()}\n    t: {cam.t.tolist()}\n"
    )
    partial = load_partial_calibration(tmp_path / "rig.yaml")
    got = partial.complete({cam.name: _info(cam, (2, 2))})[cam.name]
    np.testing.assert_allclose(got.K[:2], cam.K[:2] / 2)
    assert (got.width, got.height) == (cam.width // 2, cam.height // 2)


def test_roi_outside_the_sensor_names_camera_and_field():
    full = load_calibration(EXAMPLE)
    cam = full[full.names[0]]
    info = _info(cam, (1, 1), (cam.width - 10, 0, 20, 10))
    with pytest.raises(CalibrationError, match=rf"camera '{cam.name}': field 'roi': .* outside"):
        rig_from_camera_infos({cam.name: info}, {cam.name: {"R": cam.R, "t": cam.t}})
