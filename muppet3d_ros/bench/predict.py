"""Prediction to "now": error of the predicted poses against the simulator's truth.

A simulated flock (10 birds, 4 cameras, 30 fps; the detector's noise of
:mod:`~muppet3d_ros.sim.noise`) is fused frame set by frame set. After each
frame set at ``t`` the poses are predicted ``h`` ahead and compared with the
truth at ``t + h`` (a frame of the sequence: ``h`` in whole frame periods):
by the body motion (:class:`~muppet3d_ros.core.predict.MotionPredictor`,
what ``muppet3d/predicted`` carries), by each keypoint's filter velocity
(:func:`~muppet3d_ros.core.predict.predict_to`), and the fused pose of ``t``
used as it is (what a consumer without prediction draws). Rows: one per
horizon, mean keypoint error (mm) of each, split into the body (the rigid part
that holds the anchor) and the keypoints off it (the head), the ratio to the
error at 0 ms, and the expected error the message carries (its RMS, beside
the measured RMS).
"""

from __future__ import annotations

import numpy as np

from ..core.keypoints import PIGEON
from ..core.predict import MotionPredictor, body_keypoints, predict_to
from ..offline.pipeline import SIMULATOR_WORLD, Pipeline, PipelineConfig
from ..sim.noise import DetectionNoise, noisy_sequence
from ..sim.scenario import Scenario
from ..sim.sequence import generate

HORIZONS_FRAMES = (0, 1, 2, 3)  # 0, 33, 67, 100 ms at 30 fps
# A fused identity is scored against the animal whose truth it lies within this of (m).
MATCH_M = 0.1
KINDS = ("predicted", "filter", "last")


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
    """Per horizon (frames): ``(N, K)`` keypoint errors (m) of each of :data:`KINDS` and the
    expected errors the prediction gave, NaN where a keypoint is not scored."""
    seq = generate(Scenario(n_animals=n_animals, duration_s=duration_s, seed=seed))
    pipeline = Pipeline(seq.rig, seq.rig.names, PipelineConfig(algorithm=SIMULATOR_WORLD))
    predictor = MotionPredictor(body_keypoints(PIGEON))
    horizon_max = max(HORIZONS_FRAMES)
    errors: dict[int, dict[str, list]] = {
        h: {k: [] for k in (*KINDS, "expected")} for h in HORIZONS_FRAMES
    }
    outputs = (
        out
        for views in noisy_sequence(seq, DetectionNoise())
        for det in views
        for out in pipeline.push(det)
    )
    for out in outputs:
        predictor.update(out.motion, out.world.up)
        t = int(np.argmin(np.abs(seq.stamps_ns - out.stamp_ns)))
        confirmed = out.state == 1
        # The first second: identities still forming.
        if t < seq.scenario.fps or t + horizon_max >= seq.n_frames or not confirmed.any():
            continue
        animal = _truth_of(out.keypoints, seq.poses3d[t])
        scored = confirmed & (animal >= 0)
        for h in HORIZONS_FRAMES:
            truth = seq.poses3d[t + h][animal[scored]]
            stamp = out.stamp_ns + int(seq.stamps_ns[t + h] - seq.stamps_ns[t])
            pred = predictor.predict(stamp)
            assert pred is not None
            poses = {
                "predicted": pred.keypoints,
                "filter": predict_to(out.motion, stamp).keypoints,
                "last": out.keypoints,
            }
            err = {k: np.linalg.norm(kp[scored] - truth, axis=-1) for k, kp in poses.items()}
            # Every kind scored on the same keypoints: those all of them place.
            both = np.logical_and.reduce([np.isfinite(e) for e in err.values()])
            for k, e in err.items():
                errors[h][k].append(np.where(both, e, np.nan))
            expected = np.sqrt(3.0) * pred.position_std[scored]
            errors[h]["expected"].append(np.where(both, expected, np.nan))
    return {h: {k: np.concatenate(v) for k, v in e.items()} for h, e in errors.items()}


def _mean(e: np.ndarray, cols: np.ndarray | slice = slice(None)) -> float:
    return float(np.nanmean(e[:, cols]))


def run_bench(quick: bool) -> list[dict]:
    duration = 6.0 if quick else 20.0
    errors = prediction_errors(duration)
    fps = Scenario().fps
    body = np.asarray(body_keypoints(PIGEON))
    off = np.setdiff1d(np.arange(PIGEON.num_keypoints), body)
    base = {k: _mean(errors[0][k]) for k in KINDS}
    base_body, base_off = _mean(errors[0]["predicted"], body), _mean(errors[0]["predicted"], off)
    rows = []
    for h, e in errors.items():
        pred = e["predicted"]
        measured = pred[np.isfinite(pred)]
        rows.append(
            {
                "horizon_ms": round(1000 * h / fps),
                "keypoints": int(measured.size),
                "predicted_mm": 1000 * _mean(pred),
                "filter_velocity_mm": 1000 * _mean(e["filter"]),
                "last_pose_mm": 1000 * _mean(e["last"]),
                "predicted_vs_0ms": _mean(pred) / base["predicted"],
                "filter_velocity_vs_0ms": _mean(e["filter"]) / base["filter"],
                "last_pose_vs_0ms": _mean(e["last"]) / base["last"],
                "body_mm": 1000 * _mean(pred, body),
                "body_vs_0ms": _mean(pred, body) / base_body,
                "head_mm": 1000 * _mean(pred, off),
                "head_vs_0ms": _mean(pred, off) / base_off,
                "predicted_rms_mm": 1000 * float(np.sqrt(np.mean(measured**2))),
                "expected_rms_mm": 1000 * float(np.sqrt(np.nanmean(e["expected"] ** 2))),
            }
        )
    return rows
