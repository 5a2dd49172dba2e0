"""Speed of the 3D pose filter and the frame synchroniser.

Rows: one :class:`PoseFilter` step (9 keypoints x 3 axes, batched numpy) beside
the same model as one 54-state filterpy ``KalmanFilter`` (predict + update with
all 27 measurements), and one :meth:`FrameSynchronizer.push` per camera message
(4 cameras, complete frame sets).
"""

from __future__ import annotations

import time
from collections.abc import Callable

import numpy as np
from filterpy.common import Q_discrete_white_noise
from filterpy.kalman import KalmanFilter
from scipy.linalg import block_diag

from ..core.detections import Detections
from ..core.keypoints import NUM_KEYPOINTS
from ..core.smoothing import SmoothingConfig
from ..core.sync import FrameSynchronizer
from .pose_filter import PoseFilter

FRAME_NS = 33_333_333


def _time_us(fn: Callable[[int], object], n: int, repeats: int = 5) -> tuple[float, float]:
    """Median and p99 microseconds per call of ``fn(i)`` over ``n`` calls (best of repeats)."""
    best: np.ndarray | None = None
    for r in range(repeats):
        samples = np.empty(n)
        for i in range(n):
            start = time.perf_counter()
            fn(r * n + i)
            samples[i] = time.perf_counter() - start
        if best is None or np.median(samples) < np.median(best):
            best = samples
    assert best is not None
    return float(np.median(best) * 1e6), float(np.percentile(best, 99) * 1e6)


def _filterpy_54(cfg: SmoothingConfig) -> Callable[[int, np.ndarray], None]:
    dt = FRAME_NS * 1e-9
    kf = KalmanFilter(dim_x=6 * NUM_KEYPOINTS, dim_z=3 * NUM_KEYPOINTS)
    one_f = np.array([[1.0, dt], [0.0, 1.0]])
    one_q = Q_discrete_white_noise(dim=2, dt=dt, var=cfg.accel_std**2)
    channels = 3 * NUM_KEYPOINTS
    kf.F = block_diag(*[one_f] * channels)
    kf.Q = block_diag(*[one_q] * channels)
    kf.H = np.zeros((channels, 2 * channels))
    kf.H[np.arange(channels), 2 * np.arange(channels)] = 1.0
    kf.R = np.eye(channels) * cfg.measurement_std**2

    def step(_i: int, z: np.ndarray) -> None:
        kf.predict()
        kf.update(z.reshape(-1))

    return step


def run_bench(quick: bool) -> list[dict]:
    n = 300 if quick else 2000
    cfg = SmoothingConfig()
    rng = np.random.default_rng(0)
    z = rng.normal(0.0, 0.01, (NUM_KEYPOINTS, 3))
    conf = np.ones(NUM_KEYPOINTS)
    rows = []

    pf = PoseFilter(cfg)
    med, p99 = _time_us(lambda i: pf.step(i * FRAME_NS, z, conf), n)
    rows.append({"stage": "PoseFilter.step (batched numpy)", "median_us": med, "p99_us": p99})
    fp = _filterpy_54(cfg)
    med, p99 = _time_us(lambda i: fp(i, z), n // 4)
    rows.append({"stage": "filterpy KalmanFilter, 54 states", "median_us": med, "p99_us": p99})

    cams = ["cam0", "cam1", "cam2", "cam3"]
    sync = FrameSynchronizer(cams, 5_000_000, 100_000_000, 1_000_000_000)
    dets = [Detections.empty(camera=c) for c in cams]

    def push(i: int) -> None:
        det = dets[i % 4]
        det.stamp_ns = (i // 4) * FRAME_NS
        sync.push(det, det.stamp_ns)

    med, p99 = _time_us(push, 4 * n, repeats=1)
    rows.append({"stage": "FrameSynchronizer.push (4 cameras)", "median_us": med, "p99_us": p99})
    return rows
