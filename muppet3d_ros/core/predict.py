"""Each identity's keypoints predicted to a given instant, with the prediction's expected error.

A stimulus drawn from the newest fused pose is as old as the image-to-pose
latency plus the display's own delay; the 3D filter's constant-velocity model
says where each keypoint is by then. :func:`predict_to` advances a
:class:`~muppet3d_ros.core.smoothing.FilterSnapshot` as
:meth:`PoseFilterBank.predict <muppet3d_ros.core.smoothing.PoseFilterBank.predict>`
would (positions along the velocity, covariance grown by the white-acceleration
noise, keypoints unmeasured beyond ``max_coast_s`` forgotten), without stepping
the filters themselves. An instant before a filter's stamp gives that filter's
estimate unchanged: the filter does not run backwards.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .smoothing import FilterSnapshot, propagated_covariance, white_acceleration_noise

# E|e|^2 of an isotropic 3D Gaussian error is 3 times its per-axis variance.
_AXES = 3.0


@dataclass(frozen=True)
class Prediction:
    """Keypoints of every identity at ``stamp_ns`` (row ``b``: ``ids[b]``); NaN where unknown."""

    stamp_ns: int
    ids: np.ndarray  # (B,)
    keypoints: np.ndarray  # (B, K, 3) metres
    velocity: np.ndarray  # (B, K, 3) m/s
    position_std: np.ndarray  # (B, K) metres per axis
    age_s: np.ndarray  # (B,) seconds since the identity was last measured (NaN: never)

    @property
    def expected_error_m(self) -> np.ndarray:
        """``(B,)`` expected 3D error of the keypoints (see :func:`expected_error_m`)."""
        return expected_error_m(self.position_std)


def expected_error_m(position_std: np.ndarray) -> np.ndarray:
    """``(..., K)`` per-axis stds as the root mean square 3D error over the known keypoints.

    NaN where no keypoint is known.
    """
    var = _AXES * np.square(np.asarray(position_std, dtype=np.float64))
    known = np.isfinite(var)
    n = known.sum(axis=-1)
    total = np.where(known, var, 0.0).sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, np.sqrt(total / np.maximum(n, 1)), np.nan)


def predict_to(snapshot: FilterSnapshot, stamp_ns: int) -> Prediction:
    """Every filter of ``snapshot`` advanced to ``stamp_ns`` (see the module docstring)."""
    t = int(stamp_ns)
    dt = np.maximum(t - snapshot.stamp_ns, 0) * 1e-9  # (B,)
    q00, q01, q11 = white_acceleration_noise(dt, snapshot.accel_std**2)
    d = dt[:, None]
    P00, _, _ = propagated_covariance(
        snapshot.P00, snapshot.P01, snapshot.P11, d, q00[:, None], q01[:, None], q11[:, None]
    )
    x = snapshot.x + d[..., None] * snapshot.v
    at = np.maximum(t, snapshot.stamp_ns)[:, None]
    alive = snapshot.known & (at - snapshot.last_measured_ns <= snapshot.max_coast_s * 1e9)
    x = np.where(alive[..., None], x, np.nan)
    v = np.where(alive[..., None], snapshot.v, np.nan)
    std = np.where(alive, np.sqrt(P00), np.nan)
    newest = np.where(alive, snapshot.last_measured_ns, np.iinfo(np.int64).min).max(
        axis=1, initial=np.iinfo(np.int64).min
    )
    age = np.where(alive.any(axis=1), (at[:, 0] - newest) * 1e-9, np.nan)
    return Prediction(t, snapshot.ids.copy(), x, v, std, age)
