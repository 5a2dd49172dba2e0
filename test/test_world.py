"""The world frame's up axis and floor: parameters, calibration files, estimate from the animals."""

from __future__ import annotations

import math

import numpy as np
import pytest
from realdata import REALDATA

from muppet3d_ros.core.calibration import load_calibration, save_calibration
from muppet3d_ros.core.identity import AnimalGates, IdentityConfig
from muppet3d_ros.core.keypoints import PIGEON, load_skeleton
from muppet3d_ros.core.world import FloorEstimator, WorldConfig, WorldFrame, resolve_world
from muppet3d_ros.sim.rig import make_rig


def _tilted_frame(seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """A random rotation and the up axis it gives (its third column)."""
    q, _ = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q *= np.sign(np.linalg.det(q))
    return q, q[:, 2]


def _walking_poses(rotation: np.ndarray, n: int, floor: float, seed: int = 1) -> np.ndarray:
    """Animals of 3 keypoints (feet on the floor, back 5 cm up) walking over a 1 m square."""
    rng = np.random.default_rng(seed)
    xy = rng.uniform(-0.5, 0.5, size=(n, 2))
    local = np.stack(
        [
            np.c_[xy, np.zeros(n)],
            np.c_[xy + 0.02, np.zeros(n)],
            np.c_[xy, np.full(n, 0.05)],
        ],
        axis=1,
    )
    local[..., 2] += floor
    return local @ rotation.T


def test_parameters_win_over_the_calibration():
    declared = WorldFrame(np.array([0.0, 1.0, 0.0]), 0.5, "declared by rig.yaml")
    assert resolve_world(WorldConfig(), declared) is not declared
    assert resolve_world(WorldConfig(), declared).source == "declared by rig.yaml"
    both = resolve_world(WorldConfig(up=[0.0, 0.0, 2.0], floor_m=0.1), declared)
    assert both.up.tolist() == [0.0, 0.0, 1.0] and both.floor_m == 0.1
    assert both.source == "parameters"
    part = resolve_world(WorldConfig(floor_m=0.0), declared)
    assert part.up.tolist() == [0.0, 1.0, 0.0] and part.floor_m == 0.0
    assert part.source == "parameters and declared by rig.yaml"
    assert not resolve_world(WorldConfig(), WorldFrame()).known
    with pytest.raises(ValueError, match="3 numbers"):
        WorldConfig(up=[0.0, 1.0])


def test_floor_and_up_axis_are_estimated_from_where_the_animals_walk():
    rotation, up = _tilted_frame()
    poses = _walking_poses(rotation, 80, floor=-0.2)
    cameras = np.array([[0.0, 0.0, 1.8], [1.0, 0.0, 1.8]]) @ rotation.T
    est = FloorEstimator(WorldConfig(), cameras, body_length_m=0.1)
    for chunk in np.array_split(poses, 20):
        est.add(chunk)
    found = est.estimate(None)
    assert found is not None and found.known
    assert found.up @ up == pytest.approx(1.0, abs=1e-6)  # the cameras' side, not the floor's
    assert found.floor_m == pytest.approx(-0.2, abs=1e-6)
    # With the up axis known, only the floor is estimated.
    assert est.estimate(up).floor_m == pytest.approx(-0.2, abs=1e-6)


def test_no_estimate_from_too_little_or_a_line():
    rotation, _ = _tilted_frame()
    est = FloorEstimator(WorldConfig(), np.array([[0.0, 0.0, 2.0]]), body_length_m=0.1)
    est.add(_walking_poses(rotation, 30, 0.0))
    assert est.estimate(None) is None  # fewer than estimate_samples
    line = FloorEstimator(WorldConfig(), np.array([[0.0, 0.0, 2.0]]), body_length_m=0.1)
    poses = _walking_poses(np.eye(3), 100, 0.0)
    poses[..., 1] = 0.0  # all on one line: no plane
    line.add(poses)
    assert line.estimate(None) is None


def test_calibration_files_declare_and_keep_the_world(tmp_path):
    rig = make_rig()
    assert rig.world.known and rig.world.up.tolist() == [0.0, 0.0, 1.0]
    for name in ("rig.yaml", "rig.toml"):
        save_calibration(rig, tmp_path / name)
        back = load_calibration(tmp_path / name)
        assert back.world.up.tolist() == [0.0, 0.0, 1.0] and back.world.floor_m == 0.0
        assert "declared by" in back.world.source
    mouse = load_calibration(REALDATA / "mouse-4cam" / "calibration.toml")
    assert not mouse.world.known and mouse.world.up is None


def test_gates_scale_with_the_animal_and_height_needs_a_known_floor():
    cfg = IdentityConfig()
    pigeon = AnimalGates.of(cfg, PIGEON)
    assert pigeon.cluster_max_distance_m == cfg.cluster_max_distance_m
    assert (pigeon.min_body_m, pigeon.max_body_m) == (0.08, 0.6)
    mouse = AnimalGates.of(cfg, load_skeleton("mouse"))
    assert mouse.candidate_max_ray_gap_m == pytest.approx(cfg.candidate_max_ray_gap_m / 3)
    assert (mouse.min_body_m, mouse.max_body_m) == (0.02, 0.3)
    given = AnimalGates.of(IdentityConfig(min_body_size_m=0.0), load_skeleton("mouse"))
    assert given.min_body_m == 0.0 and math.isnan(IdentityConfig().min_body_size_m)
    assert not pigeon.world.known
    with pytest.raises(ValueError, match="unknown"):
        pigeon.world.heights(np.zeros(3))
