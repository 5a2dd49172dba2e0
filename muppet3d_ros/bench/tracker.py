"""Per-camera SORT: time per frame for 10, 30 and 100 targets in a 4K view.

The scene: targets of pigeon size (about 120 px boxes) spread over a
3840 x 2160 image, moving at constant velocity with 1 px detection noise, so
every frame matches every target (the steady state of a tracked group). Two
figures per size: ``Sort.update`` alone and the whole per-camera stage
(``CameraTracker.step``: validation and stamp checks, then SORT). The first
frames (track birth) are excluded. Reference rows give the published figures.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.detections import Detections
from ..core.keypoints import NUM_KEYPOINTS
from ..core.sort import CameraTracker, Sort

WIDTH, HEIGHT = 3840.0, 2160.0
BOX = 120.0
FRAME_NS = 33_333_333


def scene(n_targets: int, n_frames: int, seed: int = 0) -> list[Detections]:
    """``n_frames`` frames of ``n_targets`` well separated moving boxes with keypoints."""
    rng = np.random.default_rng(seed)
    cols = int(np.ceil(np.sqrt(n_targets * WIDTH / HEIGHT)))
    grid = np.stack(np.meshgrid(np.arange(cols), np.arange(cols)), -1).reshape(-1, 2)[:n_targets]
    pitch = WIDTH / (cols + 1)
    start = (grid + 1) * pitch
    velocity = rng.uniform(-1.0, 1.0, (n_targets, 2))
    frames = []
    for k in range(n_frames):
        centre = start + k * velocity + rng.normal(0.0, 1.0, start.shape)
        boxes = np.hstack([centre - BOX / 2, centre + BOX / 2])
        kp = np.empty((n_targets, NUM_KEYPOINTS, 3))
        kp[..., :2] = centre[:, None, :] + rng.normal(0.0, 20.0, (n_targets, NUM_KEYPOINTS, 2))
        kp[..., 2] = 0.9
        frames.append(Detections(boxes, np.full(n_targets, 0.9), kp, stamp_ns=(k + 1) * FRAME_NS))
    return frames


def _time_ms(step, frames: list[Detections], warm_up: int) -> np.ndarray:
    times = []
    for k, det in enumerate(frames):
        t0 = time.perf_counter()
        step(det)
        if k >= warm_up:
            times.append(time.perf_counter() - t0)
    return np.asarray(times) * 1e3


def run_bench(quick: bool) -> list[dict]:
    """Rows: stage, targets, frames timed, median and p99 ms per frame, µs per target."""
    n_frames = 120 if quick else 600
    warm_up = 20
    rows: list[dict] = []
    for n in (10, 30, 100) if quick else (1, 2, 5, 10, 30, 50, 100):
        frames = scene(n, n_frames)
        for name, step in (
            ("Sort.update", Sort().update),
            ("CameraTracker.step", CameraTracker().step),
        ):
            ms = _time_ms(step, frames, warm_up)
            rows.append(
                {
                    "stage": name,
                    "targets": n,
                    "frames": len(ms),
                    "median_ms": float(np.median(ms)),
                    "p99_ms": float(np.percentile(ms, 99)),
                    "us_per_target": float(np.median(ms) * 1e3 / n),
                }
            )
    rows.append(
        {
            "stage": "reference: SORT paper (Bewley 2016), MOT15, Python",
            "targets": "MOT15",
            "median_ms": 1e3 / 260.0,
        }
    )
    rows.append(
        {
            "stage": "reference: filterpy SORT update, 10 targets (REFERENCE.md)",
            "targets": 10,
            "median_ms": 0.34,
        }
    )
    return rows
