"""aniposelib's triangulation on our rig agrees with ours on exact projections."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from muppet3d_ros.bench.triangulation import anipose_camera_group
from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.triangulation import triangulate, triangulate_dlt

pytest.importorskip(
    "aniposelib.cameras",
    reason="aniposelib is not installed (requirements-nodeps.txt; scripts/setup_venv.sh)",
)

EXAMPLE = Path(__file__).resolve().parents[1] / "config" / "calibration_example.yaml"


@pytest.fixture(scope="module")
def scene():
    rig = load_calibration(EXAMPLE)
    rng = np.random.default_rng(3)
    X = rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 0.8], size=(200, 3))
    px = rig.project(X)
    assert np.isfinite(px).all() and all(c.in_image(px[i]).all() for i, c in enumerate(rig))
    assert np.abs(rig[0].dist).max() > 0.1  # lens distortion is really exercised
    return rig, anipose_camera_group(rig), X, px


def test_camera_group_projects_as_our_rig(scene) -> None:
    _, group, X, px = scene
    np.testing.assert_allclose(group.project(X), px, atol=1e-6)


def test_triangulate_on_exact_projections_matches_ours_to_1e6_m(scene) -> None:
    rig, group, X, px = scene
    ours_dlt = triangulate_dlt(rig.extrinsics, rig.undistort(px))
    ours = triangulate(rig, px[:, :, None], np.ones((*px.shape[:2], 1))).points[:, 0]
    theirs = group.triangulate(px)  # distorted pixels, undistorted by aniposelib
    theirs_normalised = group.triangulate(rig.undistort(px), undistort=False)
    assert theirs.shape == X.shape
    for mine in (ours_dlt, ours):
        np.testing.assert_allclose(theirs, mine, atol=1e-6)
        np.testing.assert_allclose(theirs_normalised, mine, atol=1e-6)
    np.testing.assert_allclose(theirs, X, atol=1e-6)


def test_triangulate_ransac_on_exact_projections_matches_ours_to_1e6_m(scene) -> None:
    rig, group, X, px = scene
    ours = triangulate(rig, px[:, :20, None], np.ones((len(rig), 20, 1))).points[:, 0]
    theirs, picked, _, errors = group.triangulate_ransac(px[:, :20])
    np.testing.assert_allclose(theirs, ours, atol=1e-6)
    np.testing.assert_allclose(theirs, X[:20], atol=1e-6)
    assert picked.shape == (len(rig), 20, 1) and (errors < 1e-3).all()
