"""PoseFilter: agreement with filterpy, constant-velocity recovery, coasting, gating."""

from __future__ import annotations

import math

import numpy as np
import pytest
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter

from muppet3d_ros.bench.pose_filter import PoseFilter
from muppet3d_ros.core.smoothing import FilterState, PoseFilterBank, SmoothingConfig

K = 9
FPS_NS = 33_333_333


def truth(t_s: np.ndarray) -> np.ndarray:
    """(T, K, 3) keypoints moving at constant velocity, each keypoint its own."""
    base = np.linspace(0, 1, K * 3).reshape(K, 3)
    vel = np.array([0.8, -0.3, 0.1])
    return base[None] + t_s[:, None, None] * vel


@pytest.mark.parametrize("memory_s", [math.inf, 0.05])
def test_matches_filterpy_kalman_filter_per_channel(memory_s):
    cfg = SmoothingConfig(
        accel_std=5.0, measurement_std=0.02, gate_probability=0.0, velocity_memory_s=memory_s
    )
    rng = np.random.default_rng(1)
    stamps = np.cumsum(rng.integers(20_000_000, 50_000_000, size=30))  # irregular dt
    z = truth(stamps * 1e-9) + rng.normal(0, 0.02, (30, K, 3))
    conf = rng.uniform(0.3, 1.0, (30, K))
    pf = PoseFilter(cfg)
    ours = np.stack([pf.step(int(s), z[i], conf[i]).keypoints for i, s in enumerate(stamps)])

    k, a = 4, 1  # one channel through filterpy's textbook filter
    kf = KalmanFilter(dim_x=2, dim_z=1)
    kf.H = np.array([[1.0, 0.0]])
    kf.x = np.array([[z[0, k, a]], [0.0]])
    kf.P = np.diag([(0.02 / conf[0, k]) ** 2, cfg.init_velocity_std**2])
    ref = [z[0, k, a]]
    for i in range(1, 30):
        dt = (stamps[i] - stamps[i - 1]) * 1e-9
        # Constant velocity, or a velocity forgotten over memory_s.
        decay = math.exp(-dt / memory_s)
        reach = dt if math.isinf(memory_s) else memory_s * (1.0 - decay)
        kf.F = np.array([[1.0, reach], [0.0, decay]])
        kf.Q = Q_discrete_white_noise(dim=2, dt=dt, var=cfg.accel_std**2)
        kf.predict()
        kf.update(z[i, k, a], R=(0.02 / conf[i, k]) ** 2)
        ref.append(kf.x[0, 0])
    np.testing.assert_allclose(ours[:, k, a], ref, rtol=0, atol=1e-12)


def test_constant_velocity_truth_recovered():
    cfg = SmoothingConfig(measurement_std=0.01, accel_std=0.3, velocity_memory_s=math.inf)
    rng = np.random.default_rng(2)
    stamps = np.arange(120) * FPS_NS
    gt = truth(stamps * 1e-9)
    z = gt + rng.normal(0, 0.01, gt.shape)
    pf = PoseFilter(cfg)
    outs = [pf.step(int(s), z[i]) for i, s in enumerate(stamps)]
    est = np.stack([o.keypoints for o in outs])
    raw_err = np.linalg.norm(z[60:] - gt[60:], axis=-1).mean()
    est_err = np.linalg.norm(est[60:] - gt[60:], axis=-1).mean()
    assert est_err < 0.5 * raw_err
    np.testing.assert_allclose(
        outs[-1].velocity, np.broadcast_to([0.8, -0.3, 0.1], (K, 3)), atol=0.1
    )
    assert outs[-1].state == FilterState.TRACKING and outs[-1].updated.all()


def test_coasting_then_lost_with_bounded_growth():
    cfg = SmoothingConfig(
        measurement_std=0.005, accel_std=2.0, max_coast_s=0.5, velocity_memory_s=math.inf
    )
    stamps = np.arange(60) * FPS_NS
    gt = truth(stamps * 1e-9)
    pf = PoseFilter(cfg)
    for i in range(30):
        pf.step(int(stamps[i]), gt[i])
    stds = []
    for i in range(30, 60):
        out = pf.step(int(stamps[i]))
        if (stamps[i] - stamps[29]) * 1e-9 <= 0.5:
            assert out.state == FilterState.COASTING
            # the prediction follows the constant velocity
            np.testing.assert_allclose(out.keypoints, gt[i], atol=0.02)
            stds.append(out.position_std[0])
        else:
            assert out.state == FilterState.LOST
            assert np.isnan(out.keypoints).all()
    assert np.all(np.diff(stds) > 0)
    # piecewise-constant acceleration bound after 0.5 s: ~ s_a t^2 / 2 plus velocity error
    assert stds[-1] < 0.5
    # a measurement after the loss restarts the identity
    out = pf.step(int(60 * FPS_NS), gt[-1])
    assert out.state == FilterState.TRACKING and np.allclose(out.keypoints, gt[-1])


def test_partial_measurement_coasts_only_missing_keypoints():
    pf = PoseFilter(SmoothingConfig())
    gt = truth(np.arange(10) * FPS_NS * 1e-9)
    for i in range(9):
        pf.step(i * FPS_NS, gt[i])
    z = gt[9].copy()
    z[2] = np.nan
    out = pf.step(9 * FPS_NS, z)
    assert out.state == FilterState.TRACKING
    assert not out.updated[2] and out.updated[np.arange(K) != 2].all()
    assert np.isfinite(out.keypoints[2]).all()


def test_gate_rejects_one_metre_jump_then_reinitialises_after_repeats():
    cfg = SmoothingConfig(gate_reset_after=3)
    pf = PoseFilter(cfg)
    gt = truth(np.arange(40) * FPS_NS * 1e-9)
    for i in range(30):
        pf.step(i * FPS_NS, gt[i])
    jump = gt[30].copy()
    jump[7] += [1.0, 0.0, 0.0]
    out = pf.step(30 * FPS_NS, jump)
    assert out.gated[7] and out.gated.sum() == 1
    assert np.linalg.norm(out.keypoints[7] - gt[30, 7]) < 0.02
    # a normal next frame is accepted again
    out = pf.step(31 * FPS_NS, gt[31])
    assert out.updated.all() and not out.gated.any()
    # a jump that persists is taken as the new position on the third frame
    for i, expect_gated in zip(range(32, 35), (True, True, False), strict=True):
        z = gt[i].copy()
        z[7] += 1.0
        out = pf.step(i * FPS_NS, z)
        assert out.gated[7] == expect_gated
    np.testing.assert_allclose(out.keypoints[7], gt[34, 7] + 1.0)


def test_stamp_backwards_resets_and_low_confidence_weighs_less():
    pf = PoseFilter(SmoothingConfig(gate_probability=0.0))
    pf.step(10 * FPS_NS, np.zeros((K, 3)))
    out = pf.step(5 * FPS_NS, np.ones((K, 3)))
    np.testing.assert_allclose(out.keypoints, 1.0)
    a = PoseFilter(SmoothingConfig(gate_probability=0.0))
    b = PoseFilter(SmoothingConfig(gate_probability=0.0))
    for pf in (a, b):
        pf.step(0, np.zeros((K, 3)))
    za = a.step(FPS_NS, np.full((K, 3), 0.05), np.full(K, 1.0)).keypoints
    zb = b.step(FPS_NS, np.full((K, 3), 0.05), np.full(K, 0.2)).keypoints
    assert (np.abs(zb) < np.abs(za)).all()


def test_bad_config():
    with pytest.raises(ValueError, match="measurement_std"):
        SmoothingConfig(measurement_std=0)


def test_predict_then_update_equals_step():
    gt = truth(np.arange(12) * FPS_NS * 1e-9)
    a, b = PoseFilter(), PoseFilter()
    for i in range(10):
        a.step(i * FPS_NS, gt[i])
        b.update(gt[i], i * FPS_NS)
    predicted = b.predict(10 * FPS_NS)
    np.testing.assert_allclose(predicted, b.predict(10 * FPS_NS))  # idempotent at one stamp
    assert b.state == FilterState.COASTING
    np.testing.assert_allclose(predicted, gt[10], atol=0.02)
    np.testing.assert_allclose(b.update(gt[10], 10 * FPS_NS), a.step(10 * FPS_NS, gt[10]).keypoints)
    assert b.last is not None and b.last.state == FilterState.TRACKING


def test_bank_rows_equal_independent_filters():
    """A bank gives, row by row, exactly the numbers of one PoseFilter per identity."""
    from muppet3d_ros.core.smoothing import PoseFilterBank

    cfg = SmoothingConfig(gate_reset_after=2)
    rng = np.random.default_rng(7)
    bank = PoseFilterBank(cfg)
    single: dict[int, PoseFilter] = {}
    stamp = 0
    for f in range(80):
        if f in (0, 5, 20):  # identities join at different times, so clocks differ
            new = [f + 1, f + 2]
            bank.add(new)
            single.update({i: PoseFilter(cfg) for i in new})
        if f == 30:
            bank.remove([6])
            del single[6]
        stamp = stamp - 50_000_000 if f == 40 else stamp + int(rng.integers(20, 60)) * 1_000_000
        pred = bank.predict(stamp)
        ids = bank.ids.tolist()
        assert ids == sorted(single)
        for m, i in enumerate(ids):
            np.testing.assert_array_equal(pred[m], single[i].predict(stamp))
        z = truth(np.full(1, stamp * 1e-9))[0][None] + rng.normal(0, 0.01, (len(ids), K, 3))
        z[rng.random((len(ids), K)) < 0.2] = np.nan  # missing keypoints
        z[rng.random((len(ids), K)) < 0.05] += 1.0  # jumps the gate rejects
        if f in range(45, 80):
            z[0] = np.nan  # one identity unseen long enough to be lost
        conf = rng.uniform(0.0, 1.0, (len(ids), K))
        out = bank.step(stamp, z, conf)
        for m, i in enumerate(ids):
            ref = single[i].step(stamp, z[m], conf[m])
            np.testing.assert_array_equal(out[m], ref.keypoints)
            np.testing.assert_array_equal(bank.v[m], ref.velocity)
            np.testing.assert_array_equal(bank.updated[m], ref.updated)
            np.testing.assert_array_equal(bank.gated[m], ref.gated)
            assert bank.state[m] == ref.state
    assert {FilterState(s) for s in bank.state} >= {FilterState.TRACKING, FilterState.LOST}
    with pytest.raises(ValueError, match="overlap"):
        bank.add([bank.ids[0]])


def test_a_trusted_measurement_the_gate_rejects_restarts_the_keypoint_there():
    """A keypoint started at a wrong point learns a wild velocity from the next, right
    one and then gates the right ones; three agreeing views end that at once."""
    gt = truth(np.arange(12) * FPS_NS * 1e-9)
    conf = np.full((1, K), 0.9)
    errors = {}
    for trusted in (False, True):
        bank = PoseFilterBank(SmoothingConfig())
        bank.add([1])
        wrong = gt[0].copy()
        wrong[4] += [0.0, 0.3, 0.0]
        bank.step(0, wrong[None], conf)
        errors[trusted] = [
            np.linalg.norm(
                bank.step(i * FPS_NS, gt[i][None], conf, np.full((1, K), trusted))[0, 4] - gt[i, 4]
            )
            for i in range(1, 10)
        ]
    # Untrusted, the keypoint runs off for gate_reset_after frames (0.3 m and more).
    assert max(errors[False]) > 0.25, errors
    assert max(errors[True][1:]) < 0.005, errors
