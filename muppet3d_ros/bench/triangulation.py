"""Triangulation: batched vs per-point-loop DLT, and the full robust triangulation.

The scene: 10, 30 and 50 animals x 9 keypoints inside the volume seen by the
four cameras of ``config/calibration_example.yaml`` (1920 x 1080, with lens
distortion), 2 px pixel noise. Rows per size, all measured in the same run on
the same input:

- ``dlt_batched``: :func:`triangulate_dlt` (one batched SVD) on undistorted
  normalised coordinates;
- ``dlt_loop``: :func:`triangulate_pointwise_loop`, the per-point baseline, on
  the same coordinates; ``speedup`` = its median over the batched median;
- ``robust``: :func:`triangulate` on distorted pixels (undistortion, two-view
  consensus, reprojection gating, Gauss-Newton refinement), 10 % outlier views
  (50-200 px); its RMSE is dominated by the few points with 3 of 4 views wrong,
  which no per-point method can save, hence the median beside it;
- ``paper``: the 3D-MuPPET code's triangulation
  (:func:`~muppet3d_ros.core.paper.triangulate_paper`: two-view linear start,
  least squares with distortion, mean + 2 SD rejection) on the same distorted
  pixels; ``x_robust`` = its median over ``robust``'s.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..core.calibration import load_calibration
from ..core.keypoints import NUM_KEYPOINTS
from ..core.paper import triangulate_paper
from ..core.triangulation import triangulate, triangulate_dlt, triangulate_pointwise_loop

EXAMPLE_CALIBRATION = Path(__file__).resolve().parents[2] / "config" / "calibration_example.yaml"


def _time_ms(fn: Callable[[], object], repeats: int) -> np.ndarray:
    fn()  # warm-up: first-call allocations and imports
    times = np.empty(repeats)
    for i in range(repeats):
        t0 = time.perf_counter()
        fn()
        times[i] = time.perf_counter() - t0
    return times * 1e3


def _row(stage: str, animals: int, views: int, times: np.ndarray, **extra: object) -> dict:
    return {
        "stage": stage,
        "animals": animals,
        "points": animals * NUM_KEYPOINTS,
        "views": views,
        "repeats": times.size,
        "median_ms": float(np.median(times)),
        "p99_ms": float(np.percentile(times, 99)),
        **extra,
    }


def run_bench(quick: bool) -> list[dict]:
    """Rows: stage, animals, points, views, repeats, median and p99 ms, speedup, 3D error."""
    rig = load_calibration(EXAMPLE_CALIBRATION)
    P = rig.extrinsics
    repeats = 20 if quick else 200
    rng = np.random.default_rng(0)
    rows: list[dict] = []
    for animals in (10, 30, 50) if quick else (1, 2, 5, 10, 30, 50):
        X = rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 0.8], size=(animals, NUM_KEYPOINTS, 3))
        pixels = rig.project(X) + rng.normal(0.0, 2.0, (len(rig), animals, NUM_KEYPOINTS, 2))
        flat = pixels.reshape(len(rig), -1, 2)
        xy = rig.undistort(flat)
        batched = _time_ms(lambda xy=xy: triangulate_dlt(P, xy), repeats)
        loop = _time_ms(lambda xy=xy: triangulate_pointwise_loop(P, xy), repeats)
        rows.append(_row("dlt_batched", animals, len(rig), batched))
        rows.append(
            _row(
                "dlt_loop",
                animals,
                len(rig),
                loop,
                speedup=float(np.median(loop) / np.median(batched)),
            )
        )
        outliers = rng.random(pixels.shape[:3]) < 0.1
        noisy = pixels + outliers[..., None] * rng.uniform(50.0, 200.0, pixels.shape)
        conf = rng.uniform(0.5, 1.0, pixels.shape[:3])
        robust = _time_ms(lambda noisy=noisy, conf=conf: triangulate(rig, noisy, conf), repeats)
        points = triangulate(rig, noisy, conf).points
        err_mm = np.linalg.norm(points - X, axis=-1) * 1e3
        rows.append(
            _row(
                "robust",
                animals,
                len(rig),
                robust,
                rmse_mm=float(np.sqrt(np.nanmean(err_mm**2))),
                median_mm=float(np.nanmedian(err_mm)),
            )
        )
        paper = _time_ms(lambda noisy=noisy: triangulate_paper(rig, noisy), max(3, repeats // 10))
        err_mm = np.linalg.norm(triangulate_paper(rig, noisy).points - X, axis=-1) * 1e3
        rows.append(
            _row(
                "paper",
                animals,
                len(rig),
                paper,
                x_robust=float(np.median(paper) / np.median(robust)),
                rmse_mm=float(np.sqrt(np.nanmean(err_mm**2))),
                median_mm=float(np.nanmedian(err_mm)),
            )
        )
    return rows
