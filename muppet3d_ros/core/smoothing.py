"""Causal 3D smoothing of one animal's keypoints: a batched constant-velocity Kalman filter.

Model (per keypoint and axis, the textbook constant-velocity filter of filterpy's
``KalmanFilter`` with ``F = [[1, dt], [0, 1]]``, ``H = [1, 0]`` and the
piecewise-constant white acceleration noise of
``filterpy.common.Q_discrete_white_noise(dim=2, dt, var)``)::

    x = [p, v]            position (m) and velocity (m/s)
    Q = s_a^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]     s_a: acceleration std (m/s^2)
    R = (s_z / c)^2       s_z: measurement std (m), c: triangulation confidence

The three axes of a keypoint share ``F``, ``Q`` and ``R``, so they share the
covariance: one 2x2 covariance per keypoint, the filter for all K x 3 channels
runs as a few numpy operations (a 54-state filterpy ``KalmanFilter`` gives the
same numbers at about twice the cost; ``muppet3d bench smoothing`` measures both).

Each keypoint is gated on the Mahalanobis distance of its 3D innovation
(chi-square, 3 degrees of freedom): a jump no plausible motion explains is
rejected and the keypoint is predicted instead. A keypoint gated
``gate_reset_after`` times in a row is re-initialised at the measurement, so the
filter cannot lock onto a stale position. Keypoints without a measurement coast
on the prediction for up to ``max_coast_s``; after that they are NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np
from scipy.special import chdtri

from .keypoints import NUM_KEYPOINTS


class FilterState(IntEnum):
    """State of one identity's filter."""

    EMPTY = 0  # never measured (or reset): no estimate
    TRACKING = 1  # at least one keypoint measured in the last step
    COASTING = 2  # nothing measured in the last step; output is the prediction
    LOST = 3  # nothing measured for longer than max_coast_s; output is NaN


@dataclass
class SmoothingConfig:
    """Noise model and limits of :class:`PoseFilter` (SI units).

    Attributes:
        accel_std: process noise, std of the white acceleration (m/s^2).
        measurement_std: std of a triangulated keypoint at confidence 1 (m).
        init_velocity_std: velocity std of a newly initialised keypoint (m/s).
        min_confidence: confidences are clipped to at least this before scaling
            the measurement std (so a 0.01 confidence means at most 1/min x std).
        gate_probability: chi-square probability of the innovation gate; 0
            disables gating.
        gate_reset_after: consecutive gated measurements that re-initialise a
            keypoint at the measurement.
        max_coast_s: longest prediction without a measurement before a keypoint
            (and, with no keypoint left, the identity) is lost.
    """

    accel_std: float = 30.0
    measurement_std: float = 0.01
    init_velocity_std: float = 2.0
    min_confidence: float = 0.1
    gate_probability: float = 0.9999
    gate_reset_after: int = 5
    max_coast_s: float = 1.0

    def __post_init__(self) -> None:
        for name in ("accel_std", "measurement_std", "init_velocity_std", "max_coast_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"SmoothingConfig.{name} must be > 0, got {getattr(self, name)}")
        if not 0 < self.min_confidence <= 1:
            raise ValueError(
                f"SmoothingConfig.min_confidence must be in (0, 1], got {self.min_confidence}"
            )
        if not 0 <= self.gate_probability < 1:
            raise ValueError(
                f"SmoothingConfig.gate_probability must be in [0, 1), got {self.gate_probability}"
            )
        if self.gate_reset_after < 1:
            raise ValueError(
                f"SmoothingConfig.gate_reset_after must be >= 1, got {self.gate_reset_after}"
            )

    @property
    def gate_d2(self) -> float:
        """Squared Mahalanobis distance beyond which a 3D innovation is rejected."""
        if self.gate_probability == 0:
            return np.inf
        return float(chdtri(3, 1.0 - self.gate_probability))  # chi-square quantile, 3 dof


@dataclass
class FilterOutput:
    """Result of one :meth:`PoseFilter.step`.

    Attributes:
        keypoints: ``(K, 3)`` filtered positions (m), NaN where unknown or lost.
        velocity: ``(K, 3)`` filtered velocities (m/s), NaN like ``keypoints``.
        position_std: ``(K,)`` std of each position along one axis (m), NaN likewise.
        updated: ``(K,)`` measurement accepted (or started the keypoint) this step.
        gated: ``(K,)`` measurement rejected by the gate this step.
        state: the identity's :class:`FilterState` after this step.
    """

    keypoints: np.ndarray
    velocity: np.ndarray
    position_std: np.ndarray
    updated: np.ndarray
    gated: np.ndarray
    state: FilterState


class PoseFilter:
    """Kalman filter of one identity's K keypoints (see the module docstring)."""

    def __init__(self, config: SmoothingConfig | None = None, num_keypoints: int = NUM_KEYPOINTS):
        self.config = config or SmoothingConfig()
        self.num_keypoints = num_keypoints
        self._gate_d2 = self.config.gate_d2
        self.reset()

    def reset(self) -> None:
        """Forget everything (state EMPTY)."""
        k = self.num_keypoints
        self.x = np.full((k, 3), np.nan)  # positions
        self.v = np.full((k, 3), np.nan)  # velocities
        # Covariance [[P00, P01], [P01, P11]] shared by the three axes of a keypoint.
        self.P00 = np.full(k, np.nan)
        self.P01 = np.full(k, np.nan)
        self.P11 = np.full(k, np.nan)
        self.known = np.zeros(k, dtype=bool)
        self.last_measured_ns = np.zeros(k, dtype=np.int64)
        self.gated_run = np.zeros(k, dtype=np.int64)
        self.stamp_ns: int | None = None
        self.state = FilterState.EMPTY
        self.last: FilterOutput | None = None

    def predict(self, stamp_ns: int) -> np.ndarray:
        """Advance the filter to ``stamp_ns`` without a measurement (filterpy's ``predict``).

        Returns the ``(K, 3)`` predicted keypoints, NaN where unknown. Calling it
        again, or :meth:`update`, at the same stamp does not predict twice, so
        ``predict(t)`` (to reproject the expected pose) then ``update(z, t)`` is
        the intended use. A stamp earlier than the filter's means the source
        restarted: the filter resets. Keypoints unmeasured for longer than
        ``max_coast_s`` are forgotten (NaN); the state becomes COASTING, or LOST
        when no keypoint is left.
        """
        self._advance(int(stamp_ns))
        return self.x.copy()

    def _advance(self, stamp_ns: int) -> None:
        if self.stamp_ns is not None and stamp_ns < self.stamp_ns:
            self.reset()
        if self.stamp_ns is not None and stamp_ns > self.stamp_ns:
            self._predict((stamp_ns - self.stamp_ns) * 1e-9)
            expired = self.known & (
                stamp_ns - self.last_measured_ns > self.config.max_coast_s * 1e9
            )
            if expired.any():
                self._forget(expired)
            if self.known.any():
                self.state = FilterState.COASTING
            elif self.state != FilterState.EMPTY:
                self.state = FilterState.LOST
        self.stamp_ns = stamp_ns

    def update(
        self, measurement: np.ndarray, stamp_ns: int, confidence: np.ndarray | None = None
    ) -> np.ndarray:
        """Predict to ``stamp_ns`` and fuse ``measurement``; the ``(K, 3)`` filtered keypoints.

        Same as :meth:`step` but returns the keypoints only (the rest stays in
        :attr:`last`).
        """
        return self.step(stamp_ns, measurement, confidence).keypoints

    def step(
        self,
        stamp_ns: int,
        measurement: np.ndarray | None = None,
        confidence: np.ndarray | None = None,
    ) -> FilterOutput:
        """Advance to ``stamp_ns`` (see :meth:`predict`) and fuse a measurement.

        Args:
            stamp_ns: time of the measurement (frame-set stamp); dt comes from the
                previous stamp, so irregular frame intervals are handled.
            measurement: ``(K, 3)`` triangulated keypoints in metres, NaN rows
                where missing; ``None`` to predict only (coasting).
            confidence: ``(K,)`` triangulation confidence in [0, 1] scaling the
                measurement std by ``1 / max(confidence, min_confidence)``; ``None``
                for confidence 1.
        """
        cfg = self.config
        k = self.num_keypoints
        self._advance(int(stamp_ns))
        if measurement is None:
            z = np.full((k, 3), np.nan)
        else:
            z = np.asarray(measurement, dtype=np.float64).reshape(k, 3)
        has_z = np.isfinite(z).all(axis=1)
        if confidence is None:
            r = np.full(k, cfg.measurement_std**2)
        else:
            c = np.asarray(confidence, dtype=np.float64).reshape(k)
            # fmax also maps NaN to the floor
            c = np.minimum(np.fmax(c, cfg.min_confidence), 1.0)
            r = (cfg.measurement_std / c) ** 2

        y = z - self.x
        S = self.P00 + r
        d2 = (y * y).sum(axis=1) / S
        fuse = has_z & self.known
        gated = fuse & ~(d2 <= self._gate_d2)
        self.gated_run = np.where(gated, self.gated_run + 1, 0)
        restart = gated & (self.gated_run >= cfg.gate_reset_after)
        gated &= ~restart
        fuse &= ~gated & ~restart
        start = (has_z & ~self.known) | restart

        if fuse.any():
            K0 = np.where(fuse, self.P00 / S, 0.0)
            K1 = np.where(fuse, self.P01 / S, 0.0)
            yf = np.where(fuse[:, None], y, 0.0)
            self.x = self.x + K0[:, None] * yf
            self.v = self.v + K1[:, None] * yf
            # With K0 = K1 = 0 where not fused these leave P unchanged there.
            P01 = self.P01
            self.P00 = (1.0 - K0) * self.P00
            self.P01 = (1.0 - K0) * P01
            self.P11 = self.P11 - K1 * P01
        if start.any():
            self.x[start] = z[start]
            self.v[start] = 0.0
            self.P00[start] = r[start]
            self.P01[start] = 0.0
            self.P11[start] = cfg.init_velocity_std**2
            self.known |= start
            self.gated_run[start] = 0
        updated = fuse | start
        if updated.any():
            self.last_measured_ns[updated] = self.stamp_ns
            self.state = FilterState.TRACKING
        self.last = FilterOutput(
            keypoints=self.x.copy(),
            velocity=self.v.copy(),
            position_std=np.sqrt(self.P00),
            updated=updated,
            gated=gated,
            state=self.state,
        )
        return self.last

    def _forget(self, which: np.ndarray) -> None:
        # Unknown keypoints hold NaN state, so outputs need no masking.
        self.known &= ~which
        self.x[which] = np.nan
        self.v[which] = np.nan
        self.P00[which] = np.nan
        self.P01[which] = np.nan
        self.P11[which] = np.nan

    def _predict(self, dt: float) -> None:
        if dt <= 0.0:
            return
        q = self.config.accel_std**2
        self.x = self.x + dt * self.v
        P00, P01, P11 = self.P00, self.P01, self.P11
        self.P00 = P00 + 2.0 * dt * P01 + dt * dt * P11 + q * dt**4 / 4.0
        self.P01 = P01 + dt * P11 + q * dt**3 / 2.0
        self.P11 = P11 + q * dt * dt
