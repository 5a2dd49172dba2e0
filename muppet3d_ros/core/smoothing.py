"""Causal 3D smoothing of animals' keypoints: a batched constant-velocity Kalman filter.

Model (per keypoint and axis, the textbook constant-velocity filter of filterpy's
``KalmanFilter`` with ``F = [[1, dt], [0, 1]]``, ``H = [1, 0]`` and the
piecewise-constant white acceleration noise of
``filterpy.common.Q_discrete_white_noise(dim=2, dt, var)``)::

    x = [p, v]            position (m) and velocity (m/s)
    Q = s_a^2 [[dt^4/4, dt^3/2], [dt^3/2, dt^2]]     s_a: acceleration std (m/s^2)
    R = (s_z / c)^2       s_z: measurement std (m), c: triangulation confidence

An animal's keypoints do not keep a velocity for long (a head bobs, pecks,
turns), so the velocity is forgotten over ``velocity_memory_s`` (tau): a
prediction over ``dt`` moves by ``v tau (1 - exp(-dt/tau))`` and the velocity
decays by ``exp(-dt/tau)``, i.e. ``F = [[1, tau (1 - e)], [0, e]]``, ``e =
exp(-dt/tau)``. At 30 Hz this is nearly the constant-velocity filter; across
the long gaps between frame sets of an overloaded graph it keeps a velocity
learned in one interval from carrying the keypoint off in the next. With
``velocity_memory_s = inf`` it is exactly the textbook filter above.

The three axes of a keypoint share ``F``, ``Q`` and ``R``, so they share the
covariance: one 2x2 covariance per keypoint, the filter for all K x 3 channels
runs as a few numpy operations (a 54-state filterpy ``KalmanFilter`` gives the
same numbers at about twice the cost; ``muppet3d bench smoothing`` measures both).
:class:`PoseFilterBank` runs the filters of many identities as one batch, each
with its own clock.

Each keypoint is gated on the Mahalanobis distance of its 3D innovation
(chi-square, 3 degrees of freedom): a jump no plausible motion explains is
rejected and the keypoint is predicted instead. A keypoint gated
``gate_reset_after`` times in a row, or once with a measurement the caller
trusts more than the motion model, is re-initialised at the measurement, so
the filter cannot lock onto a stale position. Keypoints without a measurement coast
on the prediction for up to ``max_coast_s``; after that they are NaN.

:meth:`PoseFilterBank.snapshot` copies the filters' state (positions,
velocities, covariances, when each keypoint was last measured) so that a
consumer can predict every keypoint to any later instant
(:mod:`~muppet3d_ros.core.predict`) without stepping the filters.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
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
    """Noise model and limits of :class:`PoseFilterBank` (SI units).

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
        velocity_memory_s: time constant over which a keypoint's velocity is
            forgotten (s); ``inf``: constant velocity.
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
    velocity_memory_s: float = 0.05

    def __post_init__(self) -> None:
        for name in (
            "accel_std",
            "measurement_std",
            "init_velocity_std",
            "max_coast_s",
            "velocity_memory_s",
        ):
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

    def scaled(self, factor: float) -> SmoothingConfig:
        """The same noise model for an animal ``factor`` times a pigeon's size (lengths scaled)."""
        return replace(
            self,
            accel_std=self.accel_std * factor,
            measurement_std=self.measurement_std * factor,
            init_velocity_std=self.init_velocity_std * factor,
        )

    @property
    def gate_d2(self) -> float:
        """Squared Mahalanobis distance beyond which a 3D innovation is rejected."""
        if self.gate_probability == 0:
            return np.inf
        return float(chdtri(3, 1.0 - self.gate_probability))  # chi-square quantile, 3 dof


def white_acceleration_noise(dt: float, q: float) -> tuple[float, float, float]:
    """``Q``'s terms ``(q00, q01, q11)`` over ``dt`` seconds for acceleration variance ``q``."""
    return q * dt**4 / 4.0, q * dt**3 / 2.0, q * dt * dt


def propagated_covariance(
    P00: np.ndarray,
    P01: np.ndarray,
    P11: np.ndarray,
    dt: np.ndarray | float,
    q00: np.ndarray | float,
    q01: np.ndarray | float,
    q11: np.ndarray | float,
    decay: np.ndarray | float = 1.0,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``F P F^T + Q`` with ``F = [[1, dt], [0, decay]]``, term by term.

    ``decay`` 1 is the constant-velocity model; with a forgotten velocity
    ``dt`` is the distance factor ``tau (1 - decay)`` (see the module docstring).
    """
    return (
        P00 + 2.0 * dt * P01 + dt * dt * P11 + q00,
        decay * (P01 + dt * P11) + q01,
        decay * decay * P11 + q11,
    )


def velocity_transition(dt: np.ndarray | float, memory_s: float) -> tuple[np.ndarray, np.ndarray]:
    """``(distance factor, velocity decay)`` over ``dt`` for a velocity forgotten over ``memory_s``.

    A prediction moves a keypoint by ``v`` times the first and multiplies ``v`` by the second.
    """
    dt = np.asarray(dt, dtype=np.float64)
    if np.isinf(memory_s):
        return dt, np.ones_like(dt)
    decay = np.exp(-dt / memory_s)
    return memory_s * (1.0 - decay), decay


@dataclass(frozen=True)
class FilterSnapshot:
    """The filters of a :class:`PoseFilterBank` at one instant, copied (row ``b``: ``ids[b]``).

    Unknown keypoints hold NaN in ``x``, ``v`` and the covariance terms.
    """

    ids: np.ndarray  # (B,) identities, ascending
    stamp_ns: np.ndarray  # (B,) each filter's time
    x: np.ndarray  # (B, K, 3) positions (m)
    v: np.ndarray  # (B, K, 3) velocities (m/s)
    P00: np.ndarray  # (B, K) position variance per axis (m^2)
    P01: np.ndarray  # (B, K) position-velocity covariance
    P11: np.ndarray  # (B, K) velocity variance (m^2/s^2)
    last_measured_ns: np.ndarray  # (B, K) when each keypoint was last measured
    known: np.ndarray  # (B, K) whether the keypoint has an estimate
    accel_std: float  # the process noise the filters run with (m/s^2)
    max_coast_s: float  # a keypoint unmeasured for longer is forgotten


class PoseFilterBank:
    """Kalman filters of several identities' K keypoints, stepped as one batch.

    Row ``b`` is the filter of identity ``ids[b]`` (ascending); every row keeps
    its own stamp and :class:`FilterState`, so the batch gives, row by row, the
    numbers of independent filters (see the module docstring).
    """

    def __init__(self, config: SmoothingConfig | None = None, num_keypoints: int = NUM_KEYPOINTS):
        self.config = config or SmoothingConfig()
        self.num_keypoints = num_keypoints
        self._gate_d2 = self.config.gate_d2
        k = num_keypoints
        self.ids = np.zeros(0, dtype=np.int64)
        self.x = np.zeros((0, k, 3))  # positions
        self.v = np.zeros((0, k, 3))  # velocities
        # Covariance [[P00, P01], [P01, P11]] shared by the three axes of a keypoint.
        self.P00 = np.zeros((0, k))
        self.P01 = np.zeros((0, k))
        self.P11 = np.zeros((0, k))
        self.known = np.zeros((0, k), dtype=bool)
        self.last_measured_ns = np.zeros((0, k), dtype=np.int64)
        self.gated_run = np.zeros((0, k), dtype=np.int64)
        self.stamp_ns = np.zeros(0, dtype=np.int64)
        self.has_stamp = np.zeros(0, dtype=bool)
        self.state = np.zeros(0, dtype=np.int64)
        self.updated = np.zeros((0, k), dtype=bool)
        self.gated = np.zeros((0, k), dtype=bool)

    _ROW_ARRAYS = (
        "x",
        "v",
        "P00",
        "P01",
        "P11",
        "known",
        "last_measured_ns",
        "gated_run",
        "stamp_ns",
        "has_stamp",
        "state",
        "updated",
        "gated",
    )

    def __len__(self) -> int:
        return len(self.ids)

    def add(self, ids: np.ndarray | list[int]) -> None:
        """Start EMPTY filters for identities ``ids`` (not already in the bank)."""
        new = np.asarray(ids, dtype=np.int64).reshape(-1)
        if not new.size:
            return
        if np.isin(new, self.ids).any() or np.unique(new).size != new.size:
            raise ValueError(f"identities {new.tolist()} overlap the bank's {self.ids.tolist()}")
        rows = np.searchsorted(self.ids, new)
        n = new.size
        self.ids = np.insert(self.ids, rows, new)
        for name in self._ROW_ARRAYS:
            a = getattr(self, name)
            setattr(self, name, np.insert(a, rows, np.zeros((n, *a.shape[1:]), a.dtype), axis=0))
        self.reset(new)

    def remove(self, ids: np.ndarray | list[int]) -> None:
        """Drop the filters of identities ``ids``."""
        if not len(ids):
            return  # the common case, every frame set: copy no arrays
        keep = ~np.isin(self.ids, np.asarray(ids, dtype=np.int64))
        self.ids = self.ids[keep]
        for name in self._ROW_ARRAYS:
            setattr(self, name, getattr(self, name)[keep])

    def reset(self, ids: np.ndarray | list[int] | None = None) -> None:
        """Forget the filters of ``ids`` (all by default): state EMPTY."""
        rows = slice(None) if ids is None else np.isin(self.ids, np.asarray(ids, np.int64))
        self._reset_rows(rows)

    def _reset_rows(self, rows: np.ndarray | slice) -> None:
        for name in ("x", "v", "P00", "P01", "P11"):
            getattr(self, name)[rows] = np.nan
        for name in ("known", "has_stamp", "updated", "gated"):
            getattr(self, name)[rows] = False
        for name in ("last_measured_ns", "gated_run", "stamp_ns"):
            getattr(self, name)[rows] = 0
        self.state[rows] = FilterState.EMPTY

    def predict(self, stamp_ns: int) -> np.ndarray:
        """Advance every filter to ``stamp_ns`` without a measurement: ``(B, K, 3)``.

        Calling it again, or :meth:`step`, at the same stamp does not predict
        twice. A stamp earlier than a filter's means its source restarted: that
        filter resets. Keypoints unmeasured for longer than ``max_coast_s`` are
        forgotten (NaN); a filter's state becomes COASTING, or LOST when no
        keypoint is left.
        """
        self._advance(int(stamp_ns))
        return self.x.copy()

    def _advance(self, stamp_ns: int) -> None:
        # A stamp earlier than a filter's means its source restarted.
        back = self.has_stamp & (stamp_ns < self.stamp_ns)
        if back.any():
            self._reset_rows(back)
        ahead = self.has_stamp & (stamp_ns > self.stamp_ns)
        if ahead.any():
            self._predict(stamp_ns, ahead)
            expired = (
                self.known
                & ahead[:, None]
                & (stamp_ns - self.last_measured_ns > self.config.max_coast_s * 1e9)
            )
            if expired.any():
                self._forget(expired)
            any_known = self.known.any(axis=1)
            self.state = np.where(
                ahead & any_known,
                FilterState.COASTING,
                np.where(ahead & (self.state != FilterState.EMPTY), FilterState.LOST, self.state),
            )
        self.stamp_ns = np.full(len(self), stamp_ns, dtype=np.int64)
        self.has_stamp = np.ones(len(self), dtype=bool)

    def step(
        self,
        stamp_ns: int,
        measurement: np.ndarray | None = None,
        confidence: np.ndarray | None = None,
        trusted: np.ndarray | None = None,
    ) -> np.ndarray:
        """Advance every filter to ``stamp_ns`` (see :meth:`predict`) and fuse its measurement.

        Args:
            stamp_ns: time of the measurements.
            measurement: ``(B, K, 3)`` triangulated keypoints (m), NaN rows where
                missing, in the order of :attr:`ids`; ``None`` to predict only.
            confidence: ``(B, K)`` triangulation confidences; ``None`` for 1.
            trusted: ``(B, K)`` measurements more certain than the motion model
                (three views agreeing): where the gate rejects one, the filter,
                not the measurement, has gone wrong (a wrong point taught it a
                velocity), so the keypoint restarts there at once. Only trusted
                measurements teach the velocity (two views can share one wrong
                point, and across a long interval its offset would become a
                velocity the keypoint then coasts on); the others update the
                position. ``None``: every measurement is trusted that far.

        Returns:
            ``(B, K, 3)`` filtered keypoints; per-keypoint flags are in
            :attr:`updated` and :attr:`gated`, states in :attr:`state`.
        """
        cfg = self.config
        b, k = len(self), self.num_keypoints
        self._advance(int(stamp_ns))
        if measurement is None:
            z = np.full((b, k, 3), np.nan)
        else:
            z = np.asarray(measurement, dtype=np.float64).reshape(b, k, 3)
        has_z = np.isfinite(z).all(axis=2)
        if confidence is None:
            r = np.full((b, k), cfg.measurement_std**2)
        else:
            c = np.asarray(confidence, dtype=np.float64).reshape(b, k)
            # fmax also maps NaN to the floor
            c = np.minimum(np.fmax(c, cfg.min_confidence), 1.0)
            r = (cfg.measurement_std / c) ** 2

        y = z - self.x
        S = self.P00 + r
        d2 = (y * y).sum(axis=2) / S
        fuse = has_z & self.known
        gated = fuse & ~(d2 <= self._gate_d2)
        self.gated_run = np.where(gated, self.gated_run + 1, 0)
        restart = gated & (self.gated_run >= cfg.gate_reset_after)
        if trusted is not None:
            restart |= gated & np.asarray(trusted, bool).reshape(b, k)
        gated &= ~restart
        fuse &= ~gated & ~restart
        start = (has_z & ~self.known) | restart
        # With K1 = 0 the update of P below is Joseph's form of that suboptimal gain.
        teach = fuse if trusted is None else fuse & np.asarray(trusted, bool).reshape(b, k)

        if fuse.any():
            K0 = np.where(fuse, self.P00 / S, 0.0)
            K1 = np.where(teach, self.P01 / S, 0.0)
            yf = np.where(fuse[..., None], y, 0.0)
            # With K0 = K1 = 0 where not fused these leave x, v and P unchanged there.
            self.x = self.x + K0[..., None] * yf
            self.v = self.v + K1[..., None] * yf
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
        self.last_measured_ns = np.where(updated, stamp_ns, self.last_measured_ns)
        self.state = np.where(updated.any(axis=1), FilterState.TRACKING, self.state)
        self.updated, self.gated = updated, gated
        return self.x.copy()

    def snapshot(self) -> FilterSnapshot:
        """A copy of every filter's state now (see :class:`FilterSnapshot`)."""
        return FilterSnapshot(
            ids=self.ids.copy(),
            stamp_ns=self.stamp_ns.copy(),
            x=self.x.copy(),
            v=self.v.copy(),
            P00=self.P00.copy(),
            P01=self.P01.copy(),
            P11=self.P11.copy(),
            last_measured_ns=self.last_measured_ns.copy(),
            known=self.known.copy(),
            accel_std=self.config.accel_std,
            max_coast_s=self.config.max_coast_s,
        )

    def _forget(self, which: np.ndarray) -> None:
        # Unknown keypoints hold NaN state, so outputs need no masking.
        self.known &= ~which
        self.x[which] = np.nan
        self.v[which] = np.nan
        self.P00[which] = np.nan
        self.P01[which] = np.nan
        self.P11[which] = np.nan

    def _predict(self, stamp_ns: int, rows: np.ndarray) -> None:
        q = self.config.accel_std**2
        # Rows share few distinct intervals (usually one, which needs no np.unique):
        # the noise terms are computed once per interval, in the scalar arithmetic
        # of a single filter.
        dts = np.zeros(len(self))
        q00, q01, q11 = np.zeros(len(self)), np.zeros(len(self)), np.zeros(len(self))
        stamps = self.stamp_ns[rows]
        distinct = stamps[:1] if (stamps == stamps[0]).all() else np.unique(stamps)
        for prev in distinct.tolist():
            dt = (stamp_ns - prev) * 1e-9
            sel = rows & (self.stamp_ns == prev)
            dts[sel] = dt
            q00[sel], q01[sel], q11[sel] = white_acceleration_noise(dt, q)
        reach, decay = velocity_transition(dts[:, None], self.config.velocity_memory_s)
        m = rows[:, None]
        P00, P01, P11 = self.P00, self.P01, self.P11
        self.x = np.where(m[..., None], self.x + reach[..., None] * self.v, self.x)
        self.v = np.where(m[..., None], decay[..., None] * self.v, self.v)
        n00, n01, n11 = propagated_covariance(
            P00, P01, P11, reach, q00[:, None], q01[:, None], q11[:, None], decay
        )
        self.P00 = np.where(m, n00, P00)
        self.P01 = np.where(m, n01, P01)
        self.P11 = np.where(m, n11, P11)
