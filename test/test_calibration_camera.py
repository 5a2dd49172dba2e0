"""The camera model against OpenCV."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from muppet3d_ros.core.camera import Camera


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
