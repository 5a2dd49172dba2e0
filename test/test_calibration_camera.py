"""The camera model against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from muppet3d_ros.core.camera import Camera, Rig


@pytest.mark.parametrize("ncoef", [0, 4, 5, 8])
def test_project_matches_cv2_project_points(ncoef: int) -> None:
    rng = np.random.default_rng(ncoef)
    dist = rng.normal(scale=0.02, size=ncoef)
    K = [[1200.0, 0.0, 950.0], [0.0, 1210.0, 530.0], [0.0, 0.0, 1.0]]
    cam = Camera("c", 1920, 1080, K, dist, cv2.Rodrigues(np.array([0.2, -0.1, 0.3]))[0],
                 [0.1, -0.2, 3.0])  # fmt: skip
    pts = rng.uniform(-1, 1, size=(500, 3))
    ours = cam.project(pts)
    ref = cv2.projectPoints(pts, cam.rvec, cam.t, cam.K, cam.dist)[0].reshape(-1, 2)
    np.testing.assert_allclose(ours, ref, rtol=0, atol=1e-9)
    # Undistortion inverts the lens model.
    xy = cam.undistort(ours)
    pc = cam.to_camera(pts)
    np.testing.assert_allclose(xy, pc[:, :2] / pc[:, 2:], atol=1e-9)


def test_project_behind_camera_and_nan_give_nan() -> None:
    cam = Camera("c", 640, 480, np.diag([500.0, 500.0, 1.0]), [], np.eye(3), np.zeros(3))
    uv = cam.project(np.array([[0.0, 0.0, -1.0], [np.nan, 0.0, 1.0], [0.0, 0.0, 2.0]]))
    assert np.isnan(uv[:2]).all()
    np.testing.assert_allclose(uv[2], [0.0, 0.0])


def _rig(seed: int) -> Rig:
    """Four cameras with different intrinsics and 0, 4, 5 and 8 distortion coefficients."""
    rng = np.random.default_rng(seed)
    cams = []
    for c, ncoef in enumerate((0, 4, 5, 8)):
        K = [[1000.0 + 50 * c, 0.0, 640.0 + c], [0.0, 1010.0 + 40 * c, 360.0 - c], [0, 0, 1]]
        R = cv2.Rodrigues(rng.normal(scale=0.3, size=3))[0]
        cams.append(Camera(f"c{c}", 1280, 720, K, rng.normal(scale=0.02, size=ncoef), R,
                           [0.1 * c, -0.2, 3.0]))  # fmt: skip
    return Rig(cams)


def test_rig_project_equals_each_camera_and_cv2() -> None:
    rig = _rig(1)
    pts = np.random.default_rng(2).uniform(-1, 1, size=(7, 9, 3))
    pts[0, 0] = np.nan
    pts[0, 1] = rig[0].center + rig[0].R[2] * -1.0  # behind camera 0
    both = rig.project(pts)
    assert both.shape == (4, 7, 9, 2)
    for c, cam in enumerate(rig):
        each = cam.project(pts)
        np.testing.assert_array_equal(np.isnan(both[c]), np.isnan(each))
        np.testing.assert_allclose(both[c], each, rtol=0, atol=1e-9)
        flat = pts.reshape(-1, 3)[2:]
        ref = cv2.projectPoints(flat, cam.rvec, cam.t, cam.K, cam.dist)[0].reshape(-1, 2)
        np.testing.assert_allclose(both[c].reshape(-1, 2)[2:], ref, rtol=0, atol=1e-9)
    assert np.isnan(both[0, 0, 1]).all()


def test_rig_arrays_follow_reassigned_camera_parameters() -> None:
    rig = _rig(3)
    before = rig.extrinsics.copy()
    assert rig.arrays is rig.arrays  # cached while nothing changes
    np.testing.assert_allclose(rig.arrays.centers, [c.center for c in rig], atol=1e-12)
    rig[2].t = rig[2].t * 2.0
    np.testing.assert_allclose(rig.extrinsics[2, :, 3], 2.0 * before[2, :, 3])
    pts = np.array([[0.1, 0.2, 0.3]])
    np.testing.assert_allclose(rig.project(pts)[2], rig[2].project(pts), rtol=0, atol=1e-9)
    with pytest.raises(ValueError):
        rig.arrays.R[0, 0, 0] = 1.0  # the stack is read-only, so it cannot drift from the cameras


def test_rig_undistort_equals_each_camera_and_inverts_projection() -> None:
    rig = _rig(1)
    pts = np.random.default_rng(3).uniform(-0.5, 0.5, size=(6, 9, 3)) + np.array([0, 0, 0.1])
    pixels = rig.project(pts)
    pixels[1, 0, 0] = np.nan
    both = rig.undistort(pixels)
    for c, cam in enumerate(rig):
        np.testing.assert_array_equal(both[c], cam.undistort(pixels[c]))
        # Undistorted normalised coordinates are the camera-frame rays of the points.
        pc = cam.to_camera(pts)
        ok = np.isfinite(pixels[c]).all(axis=-1) & cam.in_image(pixels[c])
        np.testing.assert_allclose(both[c][ok], (pc[..., :2] / pc[..., 2:])[ok], atol=1e-7)
    assert np.isnan(both[1, 0, 0]).all()
    with pytest.raises(ValueError, match="expected"):
        rig.undistort(pixels[:2])
