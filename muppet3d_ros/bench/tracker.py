"""Per-camera SORT: time per frame for 10, 30 and 100 targets in a 4K view.

The scene: targets of pigeon size (about 120 px boxes) spread over a
3840 x 2160 image, moving at constant velocity with 1 px detection noise, so
every frame matches every target (the steady state of a tracked group). Three
figures per size, measured in the same run on the same frames: ``Sort.update``
alone, the whole per-camera stage (``CameraTracker.step``: validation and stamp
checks, then SORT), and the textbook SORT with one filterpy filter per track
(:mod:`._filterpy_sort`), whose ``x_Sort.update`` is its median over ours. The
first frames (track birth) are excluded.
"""

from __future__ import annotations

import time

import numpy as np

from ..core.detections import Detections
from ..core.keypoints import NUM_KEYPOINTS
from ..core.sort import CameraTracker, Sort, SortConfig
from ._filterpy_sort import FilterpySort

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
    """Rows: stage, targets, frames timed, median and p99 ms per frame, µs per target, and
    for the per-track filterpy SORT its median over ``Sort.update``'s, measured alike."""
    n_frames = 120 if quick else 600
    warm_up = 20
    rows: list[dict] = []
    for n in (10, 30, 100) if quick else (1, 2, 5, 10, 30, 50, 100):
        frames = scene(n, n_frames)
        config = SortConfig()
        peer = FilterpySort(config.max_age, config.min_hits, config.iou_threshold)
        medians = {}
        for name, step in (
            ("Sort.update", Sort(config).update),
            ("CameraTracker.step", CameraTracker(config).step),
            ("filterpy SORT, per-track loop", lambda det, peer=peer: peer.update(det.boxes)),
        ):
            ms = _time_ms(step, frames, warm_up)
            medians[name] = float(np.median(ms))
            rows.append(
                {
                    "stage": name,
                    "targets": n,
                    "frames": len(ms),
                    "median_ms": medians[name],
                    "p99_ms": float(np.percentile(ms, 99)),
                    "us_per_target": float(np.median(ms) * 1e3 / n),
                }
            )
        rows[-1]["x_Sort.update"] = medians[rows[-1]["stage"]] / medians["Sort.update"]
    return rows
