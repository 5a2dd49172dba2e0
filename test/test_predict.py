"""MotionPredictor: a turning rigid body predicted ahead, an expected error that is measured."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from muppet3d_ros.core.keypoints import PIGEON
from muppet3d_ros.core.predict import (
    MotionConfig,
    MotionPredictor,
    body_keypoints,
    predict_to,
    rigid_velocity,
)
from muppet3d_ros.core.smoothing import PoseFilterBank

FPS = 30.0
UP = np.array([0.0, 0.0, 1.0])
SHAPE = np.array(  # a body's keypoints about its centre (m)
    [[0.12, 0.0, 0.1], [0.0, 0.05, 0.12], [0.0, -0.05, 0.12], [-0.12, 0.0, 0.08], [0.0, 0.0, 0.03]]
)


def body_at(t_s: float, speed: float = 0.25, yaw_rate: float = 1.2) -> np.ndarray:
    """``(K, 3)`` keypoints of a body walking forward on a circle (heading = yaw_rate t)."""
    yaw = yaw_rate * t_s
    radius = speed / yaw_rate
    centre = np.array([radius * np.sin(yaw), radius * (1 - np.cos(yaw)), 0.0])
    return centre + SHAPE @ Rotation.from_rotvec(UP * yaw).as_matrix().T


def run(seconds: float, noise_m: float, seed: int = 0):
    """Filter and predictor fed noisy views of :func:`body_at`; yields (t, predictor, bank)."""
    rng = np.random.default_rng(seed)
    bank = PoseFilterBank(num_keypoints=len(SHAPE))
    bank.add([7])
    predictor = MotionPredictor()
    for i in range(int(seconds * FPS)):
        t = i / FPS
        z = body_at(t) + rng.normal(0.0, noise_m, SHAPE.shape)
        bank.step(round(t * 1e9), z[None])
        predictor.update(bank.snapshot(), UP)
        yield t, predictor, bank


def test_rigid_velocity_recovers_a_turn_exactly() -> None:
    omega = np.array([0.0, 0.0, 1.5])
    vel = np.array([0.2, -0.1, 0.0])
    x = SHAPE + np.array([1.0, 2.0, 0.0])
    centre = x.mean(axis=0)
    v = vel + np.cross(omega, x - centre)
    for up in (UP, None):
        c, v_fit, w_fit = rigid_velocity(x, v, up)
        assert np.allclose(c, centre) and np.allclose(v_fit, vel) and np.allclose(w_fit, omega)
    assert rigid_velocity(np.full((3, 3), np.nan), np.zeros((3, 3)), UP) is None


def test_body_motion_beats_the_filter_velocity_and_the_last_pose() -> None:
    errors = {"body": [], "filter": [], "last": []}
    horizon_s = 0.1
    for t, predictor, bank in run(4.0, noise_m=0.003):
        if t < 1.0:
            continue
        truth = body_at(t + horizon_s)
        stamp = round((t + horizon_s) * 1e9)
        at = predictor.predict(stamp)
        errors["body"].append(np.linalg.norm(at.keypoints[0] - truth, axis=-1).mean())
        filt = predict_to(bank.snapshot(), stamp).keypoints[0]
        errors["filter"].append(np.linalg.norm(filt - truth, axis=-1).mean())
        errors["last"].append(np.linalg.norm(bank.x[0] - truth, axis=-1).mean())
    mean = {k: float(np.mean(v)) for k, v in errors.items()}
    # 25 mm travelled in 100 ms; the body motion keeps the error near the noise (4.8 mm).
    assert mean["body"] < 0.008, mean
    assert mean["body"] < 0.5 * mean["filter"] and mean["body"] < 0.3 * mean["last"], mean


def test_expected_error_is_calibrated_against_what_it_is() -> None:
    cfg = MotionConfig()
    expected, measured = {0.0: [], 0.1: []}, {0.0: [], 0.1: []}
    uncalibrated_std = None
    for t, predictor, bank in run(6.0, noise_m=0.004, seed=1):
        at = predictor.predict(round(t * 1e9))
        if uncalibrated_std is None and t > 0.15:
            # Too few residuals yet: the filter's own covariance.
            assert predictor.calibration.counts().max() < cfg.min_residuals
            uncalibrated_std = at.position_std[0]
            assert np.allclose(uncalibrated_std, np.sqrt(bank.P00[0]))
        if t < 3.0:
            continue
        for h in expected:
            at = predictor.predict(round((t + h) * 1e9))
            expected[h].append(np.mean(3 * at.position_std[0] ** 2))
            measured[h].append(np.mean(np.square(at.keypoints[0] - body_at(t + h)).sum(-1)))
    for h in expected:
        ratio = np.sqrt(np.mean(expected[h]) / np.mean(measured[h]))
        assert 0.6 < ratio < 1.6, (h, ratio)
    assert np.mean(expected[0.1]) > np.mean(expected[0.0])
    assert np.sqrt(np.mean(expected[0.0])) < 0.5 * np.sqrt(3) * uncalibrated_std.mean()


def test_identities_come_and_go_and_a_restart_forgets() -> None:
    bank = PoseFilterBank(num_keypoints=len(SHAPE))
    bank.add([1, 2])
    predictor = MotionPredictor()
    assert predictor.predict(0) is None
    for i in range(10):
        bank.step(round(i / FPS * 1e9), np.stack([body_at(i / FPS), body_at(i / FPS) + 1.0]))
        predictor.update(bank.snapshot(), UP)
    bank.remove([2])
    predictor.update(bank.snapshot(), UP)
    at = predictor.predict(round(0.5 * 1e9))
    assert at.ids.tolist() == [1] and np.isfinite(at.keypoints).all()
    # Moving with its body, not standing still.
    assert np.linalg.norm(at.keypoints[0] - bank.x[0], axis=-1).min() > 0.02
    restarted = PoseFilterBank(num_keypoints=len(SHAPE))
    restarted.add([1])
    restarted.step(0, body_at(0.0)[None])
    predictor.update(restarted.snapshot(), UP)
    assert np.allclose(predictor.predict(round(0.1 * 1e9)).keypoints[0], body_at(0.0))


def test_the_body_is_the_rigid_part_with_the_anchor() -> None:
    assert body_keypoints(PIGEON) == (4, 5, 6, 7, 8)
    with pytest.raises(ValueError, match="window_s"):
        MotionConfig(window_s=0.0)
