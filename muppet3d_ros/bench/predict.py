"""Prediction to "now": error of the filter's prediction against the simulator's truth.

A simulated flock (10 birds, 4 cameras, 30 fps; the detector's noise of
:mod:`~muppet3d_ros.sim.noise`) is fused frame set by frame set. After each
frame set at ``t`` the poses are predicted ``h`` ahead
(:func:`~muppet3d_ros.core.predict.predict_to`) and compared with the truth
at ``t + h`` (a frame of the sequence: ``h`` in whole frame periods), next to
the fused pose of ``t`` used as it is (what a consumer without prediction
draws). Rows: one per horizon, mean and median keypoint error (mm) of both,
the ratio to the error at 0 ms, and the expected error the message carries
(its RMS, beside the measured RMS).
"""

from __future__ import annotations

import numpy as np

from ..core.predict import predict_to
from ..offline.pipeline import SIMULATOR_WORLD, Pipeline, PipelineConfig
from ..sim.noise import DetectionNoise, noisy_sequence
from ..sim.scenario import Scenario
from ..sim.sequence import generate

HORIZONS_FRAMES = (0, 1, 2, 3)  # 0, 33, 67, 100 ms at 30 fps
# A fused identity is scored against the animal whose truth it lies within this of (m).
MATCH_M = 0.1


def _truth_of(keypoints: np.ndarray, truth: np.ndarray) -> np.ndarray:
    """Per fused identity ``(M, K, 3)``: its animal's index in ``truth`` ``(A, K, 3)``, or -1."""
    with np.errstate(invalid="ignore"):
        d = np.nanmean(np.linalg.norm(keypoints[:, None] - truth[None], axis=-1), axis=-1)
    d = np.where(np.isfinite(d), d, np.inf)
    best = d.argmin(axis=1) if d.size else np.zeros(len(keypoints), np.intp)
    ok = d[np.arange(len(best)), best] < MATCH_M if d.size else np.zeros(0, bool)
    return np.where(ok, best, -1)


def prediction_errors(
    duration_s: float, n_animals: int = 10, seed: int = 3
) -> dict[int, dict[str, np.ndarray]]:
    """Per horizon (frames): keypoint errors (m) of the prediction, of the last pose, and the
    expected errors the prediction gave, over every scored keypoint."""
    seq = generate(Scenario(n_animals=n_animals, duration_s=duration_s, seed=seed))
    pipeline = Pipeline(seq.rig, seq.rig.names, PipelineConfig(algorithm=SIMULATOR_WORLD))
    outputs = [
        out
        for views in noisy_sequence(seq, DetectionNoise())
        for det in views
        for out in pipeline.push(det)
    ] + pipeline.finish()
    horizon_max = max(HORIZONS_FRAMES)
    errors: dict[int, dict[str, list]] = {
        h: {"predicted": [], "last": [], "expected": []} for h in HORIZONS_FRAMES
    }
    for out in outputs:
        t = int(np.argmin(np.abs(seq.stamps_ns - out.stamp_ns)))
        confirmed = out.state == 1
        # The first second: identities still forming.
        if t < seq.scenario.fps or t + horizon_max >= seq.n_frames or not confirmed.any():
            continue
        animal = _truth_of(out.keypoints, seq.poses3d[t])
        scored = confirmed & (animal >= 0)
        for h in HORIZONS_FRAMES:
            truth = seq.poses3d[t + h][animal[scored]]
            pred = predict_to(
                out.motion, out.stamp_ns + int(seq.stamps_ns[t + h] - seq.stamps_ns[t])
            )
            for kind, kp in (("predicted", pred.keypoints), ("last", out.keypoints)):
                err = np.linalg.norm(kp[scored] - truth, axis=-1)
                errors[h][kind].append(err[np.isfinite(err)])
            both = np.isfinite(np.linalg.norm(pred.keypoints[scored] - truth, axis=-1))
            errors[h]["expected"].append(np.sqrt(3.0) * pred.position_std[scored][both])
    return {
        h: {k: np.concatenate(v) if v else np.zeros(0) for k, v in e.items()}
        for h, e in errors.items()
    }


def run_bench(quick: bool) -> list[dict]:
    duration = 6.0 if quick else 20.0
    errors = prediction_errors(duration)
    fps = Scenario().fps
    base = float(np.mean(errors[0]["predicted"]))
    rows = []
    for h, e in errors.items():
        pred, last = e["predicted"], e["last"]
        rows.append(
            {
                "horizon_ms": round(1000 * h / fps),
                "keypoints": int(pred.size),
                "predicted_mean_mm": 1000 * float(np.mean(pred)),
                "predicted_median_mm": 1000 * float(np.median(pred)),
                "last_pose_mean_mm": 1000 * float(np.mean(last)),
                "last_pose_median_mm": 1000 * float(np.median(last)),
                "predicted_vs_0ms": float(np.mean(pred)) / base,
                "last_pose_vs_0ms": float(np.mean(last)) / base,
                "predicted_rms_mm": 1000 * float(np.sqrt(np.mean(pred**2))),
                "expected_rms_mm": 1000 * float(np.sqrt(np.mean(e["expected"] ** 2))),
            }
        )
    return rows
