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

Then the 4K outlier case (:func:`outlier_case_4k`): a simulated ten-bird loft
at 3840 x 2160, every in-image keypoint with the paper's 5 px median error and
5 % of the views 50 px off (inside a fixed 60 px gate), confidences that say
nothing about the error; rows ``robust_4k`` and ``paper_4k`` give the median
and p95 3D error of both methods on the same points.

aniposelib (when installed) on the same points, in the same run: a
``CameraGroup`` built from the rig (:func:`anipose_camera_group`: same K,
distortion, rvec/t in metres), fed the distorted pixels (it undistorts them
with ``cv2.undistortPoints`` itself, as it expects):

- ``ours_dlt``: our plain DLT from the same distorted pixels (``rig.undistort``
  then :func:`triangulate_dlt`), 2 px noise, no outliers; the reference for
- ``anipose_dlt``: ``CameraGroup.triangulate`` (JAX DLT) on those pixels;
  ``x_time`` = its median time over ``ours_dlt``'s, ``x_median_err`` and
  ``x_p95_err`` = its median and p95 3D error over ``ours_dlt``'s;
- ``anipose_ransac``: ``CameraGroup.triangulate_ransac`` (every camera subset
  per point, the one with the lowest mean reprojection error) on the outlier
  case of ``robust``, ratios over ``robust``'s; it is a per-point Python loop,
  timed with few repeats (``repeats`` column);
- ``anipose_ransac_4k``: the same on the 4K outlier case, error ratios over
  ``robust_4k``'s.

Errors are over the points a method solved (``solved``: their fraction).
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np

from ..core.calibration import load_calibration
from ..core.camera import Rig
from ..core.keypoints import NUM_KEYPOINTS
from ..core.paper import triangulate_paper
from ..core.triangulation import check_dlt_inputs, triangulate, triangulate_dlt
from ..sim.noise import DetectionNoise
from ..sim.scenario import Scenario
from ..sim.sequence import generate

EXAMPLE_CALIBRATION = Path(__file__).resolve().parents[2] / "config" / "calibration_example.yaml"


def triangulate_pointwise_loop(
    P: np.ndarray, xy: np.ndarray, weights: np.ndarray | None = None
) -> np.ndarray:
    """Plain per-point DLT with a Python loop over points and views.

    The baseline that :func:`~muppet3d_ros.core.triangulation.triangulate_dlt`
    (same arguments and result on well-posed input) is timed against.
    """
    P, xy, w = check_dlt_inputs(P, xy, weights)
    out = np.full((xy.shape[1], 3), np.nan)
    for i in range(xy.shape[1]):
        rows = []
        for c in range(P.shape[0]):
            x, y = xy[c, i]
            if not (np.isfinite(x) and np.isfinite(y) and np.isfinite(w[c, i]) and w[c, i] > 0):
                continue
            for r in (x * P[c, 2] - P[c, 0], y * P[c, 2] - P[c, 1]):
                rows.append(w[c, i] * r / np.linalg.norm(r))
        if len(rows) >= 4:
            X = np.linalg.svd(np.array(rows))[2][-1]
            out[i] = X[:3] / X[3]
    return out


def _time_ms(fn: Callable[[], object], repeats: int, warm_up: bool = True) -> np.ndarray:
    if warm_up:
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


def anipose_camera_group(rig: Rig):
    """aniposelib ``CameraGroup`` of the rig's cameras (same model, metres, rig order)."""
    from aniposelib.cameras import Camera as AniposeCamera
    from aniposelib.cameras import CameraGroup

    return CameraGroup(
        [
            AniposeCamera(
                matrix=cam.K,
                dist=cam.dist,
                size=(cam.width, cam.height),
                rvec=cam.rvec,
                tvec=cam.t,
                name=cam.name,
            )
            for cam in rig.cameras
        ]
    )


def _anipose_ransac(group, pixels: np.ndarray) -> np.ndarray:
    """``triangulate_ransac`` of distorted pixels ``(C, ..., 2)`` to points ``(..., 3)``.

    Only points seen by two cameras or more are handed over (aniposelib fails
    on a point no camera sees); the others are NaN, as ours gives.
    """
    flat = pixels.reshape(len(pixels), -1, 2)
    seen = np.isfinite(flat).all(-1).sum(0) >= 2
    out = np.full((flat.shape[1], 3), np.nan)
    if seen.any():
        out[seen] = group.triangulate_ransac(np.ascontiguousarray(flat[:, seen]))[0]
    return out.reshape(*pixels.shape[1:-1], 3)


def _errors(points: np.ndarray, truth: np.ndarray) -> dict[str, float]:
    """Median and p95 3D error (mm) over the solved points, and the fraction solved."""
    err_mm = np.linalg.norm(points - truth, axis=-1).ravel() * 1e3
    ok = np.isfinite(err_mm)
    return {
        "solved": float(ok.mean()),
        "median_mm": float(np.median(err_mm[ok])),
        "p95_mm": float(np.percentile(err_mm[ok], 95)),
    }


def _ratios(times: np.ndarray, errors: dict, ref_times: np.ndarray, ref: dict) -> dict:
    """Time and error ratios of a method over the reference (``x_time`` > 1: slower)."""
    return {
        "x_time": float(np.median(times) / np.median(ref_times)),
        "x_median_err": errors["median_mm"] / ref["median_mm"],
        "x_p95_err": errors["p95_mm"] / ref["p95_mm"],
    }


def outlier_case_4k(
    seed: int = 0,
    frames: int = 30,
    outlier_rate: float = 0.05,
    offset_px: float = 50.0,
    anipose: bool = False,
) -> dict[str, np.ndarray]:
    """3D errors (mm) of ``robust`` and ``paper`` on one 4K scene with offset views.

    ``frames`` frame sets of a ten-bird simulated sequence (its 4K rig), each
    triangulated alone as the fusion does; every in-image keypoint gets
    Gaussian noise of the paper's 5 px median, ``outlier_rate`` of the views
    move ``offset_px`` in a random direction. Confidences are uniform in
    [0.3, 1], unrelated to the error. Returns ``{"robust": err, "paper": err}``,
    each the finite errors over all frames and points; with ``anipose``, also
    ``"anipose_ransac"``: aniposelib's ``triangulate_ransac`` on the same pixels.
    """
    seq = generate(
        Scenario(n_animals=10, duration_s=frames / 30.0, width=3840, height=2160, seed=seed)
    )
    rng = np.random.default_rng(seed)
    sigma = DetectionNoise().sigma_px(3840)
    errors: dict[str, list[np.ndarray]] = {"robust": [], "paper": []}
    group = None
    if anipose:
        group = anipose_camera_group(seq.rig)
        errors["anipose_ransac"] = []
    for t in range(seq.n_frames):
        truth = seq.poses3d[t]
        pixels = seq.keypoints2d[t].copy()  # (C, A, K, 2)
        inside = (pixels >= 0).all(-1) & (pixels < [3840, 2160]).all(-1)
        pixels = pixels + rng.normal(0.0, sigma, pixels.shape)
        angle = rng.uniform(0, 2 * np.pi, pixels.shape[:3])
        off = rng.random(pixels.shape[:3]) < outlier_rate
        pixels += off[..., None] * offset_px * np.stack([np.cos(angle), np.sin(angle)], -1)
        pixels[~inside] = np.nan
        conf = np.where(inside, rng.uniform(0.3, 1.0, inside.shape), 0.0)
        results = {"robust": triangulate(seq.rig, pixels, conf), "paper": None}
        results["paper"] = triangulate_paper(seq.rig, pixels)
        points = {name: res.points for name, res in results.items()}
        if group is not None:
            points["anipose_ransac"] = _anipose_ransac(group, pixels)
        for name, pts in points.items():
            err = np.linalg.norm(pts - truth, axis=-1) * 1e3
            errors[name].append(err[np.isfinite(err)])
    return {name: np.concatenate(e) for name, e in errors.items()}


def _outlier_rows(quick: bool, anipose: bool = False) -> list[dict]:
    errors = outlier_case_4k(frames=10 if quick else 60, anipose=anipose)
    rows = [
        {
            "stage": f"{name}_4k",
            "points": int(err.size),
            "outlier_views": 0.05,
            "median_mm": float(np.median(err)),
            "p95_mm": float(np.percentile(err, 95)),
        }
        for name, err in errors.items()
    ]
    if anipose:
        robust, ransac = rows[0], rows[-1]
        ransac["x_median_err"] = ransac["median_mm"] / robust["median_mm"]
        ransac["x_p95_err"] = ransac["p95_mm"] / robust["p95_mm"]
    return rows


def _have_aniposelib() -> bool:
    try:
        import aniposelib.cameras  # noqa: F401
    except ImportError as exc:
        print(f"aniposelib rows left out: cannot import aniposelib ({exc})", file=sys.stderr)
        return False
    return True


def run_bench(quick: bool) -> list[dict]:
    """Rows: stage, animals, points, views, repeats, median and p99 ms, speedup, 3D error."""
    rig = load_calibration(EXAMPLE_CALIBRATION)
    P = rig.extrinsics
    repeats = 20 if quick else 200
    rng = np.random.default_rng(0)
    rows: list[dict] = []
    group = anipose_camera_group(rig) if _have_aniposelib() else None
    ransac_repeats = 1 if quick else 3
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
        truth = X.reshape(-1, 3)
        if group is not None:
            ours = _time_ms(lambda flat=flat: triangulate_dlt(P, rig.undistort(flat)), repeats)
            ours_err = _errors(triangulate_dlt(P, rig.undistort(flat)), truth)
            rows.append(_row("ours_dlt", animals, len(rig), ours, **ours_err))
            theirs = _time_ms(lambda flat=flat: group.triangulate(flat), repeats)
            their_err = _errors(group.triangulate(flat), truth)
            rows.append(
                _row(
                    "anipose_dlt",
                    animals,
                    len(rig),
                    theirs,
                    **_ratios(theirs, their_err, ours, ours_err),
                    **their_err,
                )
            )
        outliers = rng.random(pixels.shape[:3]) < 0.1
        noisy = pixels + outliers[..., None] * rng.uniform(50.0, 200.0, pixels.shape)
        conf = rng.uniform(0.5, 1.0, pixels.shape[:3])
        robust = _time_ms(lambda noisy=noisy, conf=conf: triangulate(rig, noisy, conf), repeats)
        points = triangulate(rig, noisy, conf).points
        err_mm = np.linalg.norm(points - X, axis=-1) * 1e3
        robust_err = _errors(points, X)
        rows.append(
            _row(
                "robust",
                animals,
                len(rig),
                robust,
                rmse_mm=float(np.sqrt(np.nanmean(err_mm**2))),
                median_mm=float(np.nanmedian(err_mm)),
                p95_mm=robust_err["p95_mm"],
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
        if group is not None:
            if animals == (10 if quick else 1):
                _anipose_ransac(group, noisy[:, :1, :3])  # JIT of every camera-subset size
            last: dict[str, np.ndarray] = {}

            def ransac(noisy=noisy, last=last) -> None:
                last["points"] = _anipose_ransac(group, noisy)

            theirs = _time_ms(ransac, ransac_repeats, warm_up=False)
            their_err = _errors(last["points"], X)
            rows.append(
                _row(
                    "anipose_ransac",
                    animals,
                    len(rig),
                    theirs,
                    **_ratios(theirs, their_err, robust, robust_err),
                    **their_err,
                )
            )
    return rows + _outlier_rows(quick, anipose=group is not None)
