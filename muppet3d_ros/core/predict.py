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

from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .keypoints import Skeleton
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


@dataclass(frozen=True)
class MotionConfig:
    """Settings of :class:`MotionPredictor` (SI units).

    Attributes:
        window_s: each keypoint's velocity is the slope of a straight line
            through its measured positions of this much recent history; longer
            averages more noise away, shorter follows turns and starts sooner.
        min_samples: measured positions a keypoint needs in the window to count.
        calibration_horizon_s: predictions of up to this long ago are checked
            against every newly measured pose.
        calibration_bins: horizon bins of the residuals up to calibration_horizon_s.
        calibration_halflife_s: weight of an old residual halves this often, so
            the expected error follows a change of behaviour or of the rig.
        min_residuals: residuals a keypoint needs before its expected error is
            the calibrated one (the filter's own covariance until then).
    """

    window_s: float = 0.2
    min_samples: int = 3
    calibration_horizon_s: float = 0.3
    calibration_bins: int = 12
    calibration_halflife_s: float = 60.0
    min_residuals: int = 50

    def __post_init__(self) -> None:
        for name in ("window_s", "calibration_horizon_s", "calibration_halflife_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"MotionConfig.{name} must be > 0, got {getattr(self, name)}")
        if self.min_samples < 2 or self.min_residuals < 1 or self.calibration_bins < 1:
            raise ValueError(
                "MotionConfig.min_samples must be >= 2 (a line), min_residuals"
                f" and calibration_bins >= 1; got {self.min_samples}, {self.min_residuals} and "
                f"{self.calibration_bins}"
            )


@dataclass(frozen=True)
class RigidMotion:
    """One animal's body motion: its keypoints ``x`` at ``stamp_ns`` turn at ``omega``
    (rad/s, axis times rate) about ``centre`` while ``centre`` moves at ``velocity``."""

    stamp_ns: int
    x: np.ndarray  # (K, 3)
    centre: np.ndarray  # (3,)
    velocity: np.ndarray  # (3,)
    omega: np.ndarray  # (3,)

    def at(self, dt_s: float) -> tuple[np.ndarray, np.ndarray]:
        """Keypoints and their velocities ``dt_s`` after ``stamp_ns``: ``(K, 3)`` each."""
        x, v = motions_at([self], np.array([dt_s], dtype=np.float64))
        return x[0], v[0]


def _moved(motions: Sequence[RigidMotion], dt_s: np.ndarray) -> tuple[np.ndarray, ...]:
    """Keypoints ``(M, K, 3)`` of ``M`` motions ``dt_s`` ``(M,)`` after their stamps, and
    what their velocities are made of: the turned offsets from the centre, the turn
    rates and the centres' velocities."""
    x = np.stack([m.x for m in motions])
    centre = np.stack([m.centre for m in motions])[:, None]
    velocity = np.stack([m.velocity for m in motions])[:, None]
    omega = np.stack([m.omega for m in motions])
    turns = Rotation.from_rotvec(omega * dt_s[:, None]).as_matrix()
    rel = np.einsum("mkj,mij->mki", x - centre, turns)
    return centre + velocity * dt_s[:, None, None] + rel, rel, omega, velocity


def motions_at(motions: Sequence[RigidMotion], dt_s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Keypoints and velocities ``(M, K, 3)`` each of ``M`` motions ``dt_s`` ``(M,)`` after
    their stamps, all at once."""
    moved, rel, omega, velocity = _moved(motions, dt_s)
    return moved, velocity + np.cross(omega[:, None], rel)


def keypoint_velocities(
    t_s: np.ndarray, x: np.ndarray, measured: np.ndarray, min_samples: int
) -> np.ndarray:
    """``(K, 3)`` slopes of straight lines through each keypoint's measured positions.

    ``t_s`` ``(N,)``, ``x`` ``(N, K, 3)``, ``measured`` ``(N, K)``; NaN where a
    keypoint has fewer than ``min_samples`` measured positions or no time spread.
    """
    w = measured.astype(np.float64)
    n = w.sum(axis=0)  # (K,)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_mean = (w * t_s[:, None]).sum(axis=0) / n
        dt = np.where(measured, t_s[:, None] - t_mean, 0.0)  # (N, K)
        xs = np.where(measured[..., None], x, 0.0)
        x_mean = xs.sum(axis=0) / n[:, None]
        dx = np.where(measured[..., None], xs - x_mean, 0.0)
        slope = (dt[..., None] * dx).sum(axis=0) / (dt * dt).sum(axis=0)[:, None]
    ok = (n >= min_samples) & np.isfinite(slope).all(axis=1)
    return np.where(ok[:, None], slope, np.nan)


def position_noise(t_s: np.ndarray, x: np.ndarray) -> np.ndarray:
    """``(K,)`` squared 3D error of positions ``x`` ``(3, K, 3)`` at three instants ``t_s``.

    The middle position's distance from the line through its neighbours is
    noise wherever the motion is smooth over the three instants (an error
    ``e`` on each gives the distance a variance of ``e^2 (1 + w0^2 + w2^2)``,
    ``w`` the neighbours' interpolation weights); NaN where one is missing.
    """
    t0, t1, t2 = (float(t) for t in t_s)
    w0, w2 = (t2 - t1) / (t2 - t0), (t1 - t0) / (t2 - t0)
    d = x[1] - (w0 * x[0] + w2 * x[2])
    return np.square(d).sum(axis=1) / (1.0 + w0 * w0 + w2 * w2)


class ErrorCalibration:
    """Per keypoint, how far predictions land from what is measured later, by horizon.

    A residual (prediction minus the later estimate) holds the error of both;
    the estimate's own error (:func:`position_noise`) is taken off. Residuals
    are averaged in ``bins`` horizon bins up to ``horizon_s`` and forgotten
    with a half-life; :meth:`variance` interpolates between the bins (from the
    estimate's own error at 0 s) and grows with the horizon squared past them.
    """

    def __init__(self, num_keypoints: int, horizon_s: float, bins: int, halflife_s: float):
        self.horizon_s, self.halflife_s = horizon_s, halflife_s
        k = num_keypoints
        self._n = np.zeros((k, bins))  # residuals per bin (forgotten)
        self._h = np.zeros((k, bins))  # their horizons' sum
        self._r2 = np.zeros((k, bins))  # their squared 3D residuals' sum
        self._noise_n = np.zeros(k)
        self._noise = np.zeros(k)

    def forget(self, dt_s: float) -> None:
        keep = 0.5 ** (max(dt_s, 0.0) / self.halflife_s)
        for a in (self._n, self._h, self._r2, self._noise_n, self._noise):
            a *= keep

    def add_residuals(self, horizon_s: np.ndarray, r2: np.ndarray, ok: np.ndarray) -> None:
        """Squared 3D residuals ``(M, K)`` of ``M`` predictions ``horizon_s`` ``(M,)`` ahead,
        where ``ok`` ``(M, K)``."""
        bins = self._n.shape[1]
        b = np.minimum((np.asarray(horizon_s) / self.horizon_s * bins).astype(np.intp), bins - 1)
        m, k = np.nonzero(ok)
        np.add.at(self._n, (k, b[m]), 1.0)
        np.add.at(self._h, (k, b[m]), np.asarray(horizon_s)[m])
        np.add.at(self._r2, (k, b[m]), r2[m, k])

    def add_noise(self, noise: np.ndarray) -> None:
        """Squared 3D errors ``(K,)`` of estimates (:func:`position_noise`; NaN: none)."""
        ok = np.isfinite(noise)
        self._noise_n[ok] += 1.0
        self._noise[ok] += noise[ok]

    def counts(self) -> np.ndarray:
        """``(K,)`` residuals behind each keypoint's calibration (forgotten ones partly)."""
        return self._n.sum(axis=1)

    def variance(self, horizon_s: np.ndarray) -> np.ndarray:
        """``(..., K)`` expected squared 3D error at ``horizon_s`` ``(...)``; NaN: no data."""
        h = np.asarray(horizon_s, dtype=np.float64)
        out = np.full((*h.shape, len(self._n)), np.nan)
        with np.errstate(invalid="ignore", divide="ignore"):
            noise = self._noise / self._noise_n
        for k in range(len(self._n)):
            filled = self._n[k] > 0
            if not filled.any() or not np.isfinite(noise[k]):
                continue
            hs = self._h[k, filled] / self._n[k, filled]
            own = np.maximum(self._r2[k, filled] / self._n[k, filled] - noise[k], noise[k])
            knots_h, knots_v = np.r_[0.0, hs], np.r_[noise[k], own]
            inside = np.interp(h, knots_h, knots_v)
            # Past the last bin: the growth of a velocity error, with the horizon squared.
            out[..., k] = np.where(h > hs[-1], own[-1] * np.square(h / hs[-1]), inside)
        return out


def rigid_velocity(
    x: np.ndarray, v: np.ndarray, up: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """Least-squares rigid motion ``v_k = velocity + omega x (x_k - centre)`` of keypoints.

    ``x``, ``v``: ``(K, 3)`` positions and velocities of one rigid part (NaN rows
    skipped). With ``up`` the rotation is about it (a heading that turns: the
    fit has 4 unknowns, so it stays steady on a few noisy keypoints); without,
    about any axis. Fewer than 2 keypoints: a translation; none: ``None``.
    Returns ``(centre, velocity, omega)``.
    """
    ok = np.isfinite(x).all(axis=1) & np.isfinite(v).all(axis=1)
    if not ok.any():
        return None
    xo, vo = x[ok], v[ok]
    centre = xo.mean(axis=0)
    if len(xo) < 2:
        return centre, vo.mean(axis=0), np.zeros(3)
    rel = xo - centre
    # omega x r = -[r]x omega: the columns of the rotation's unknowns, per keypoint and axis.
    cross = -np.stack(
        [
            np.stack([np.zeros(len(rel)), -rel[:, 2], rel[:, 1]], axis=1),
            np.stack([rel[:, 2], np.zeros(len(rel)), -rel[:, 0]], axis=1),
            np.stack([-rel[:, 1], rel[:, 0], np.zeros(len(rel))], axis=1),
        ],
        axis=1,
    )  # (n, 3 axes, 3 omega components)
    if up is not None:
        u = np.asarray(up, dtype=np.float64) / np.linalg.norm(up)
        cross = cross @ u[:, None]  # rotation about up only: one unknown
    a = np.concatenate([np.tile(np.eye(3), (len(rel), 1)), cross.reshape(3 * len(rel), -1)], 1)
    sol, *_ = np.linalg.lstsq(a, vo.reshape(-1), rcond=None)
    omega = sol[3] * u if up is not None else sol[3:]
    return centre, sol[:3], omega


def body_keypoints(skeleton: Skeleton) -> tuple[int, ...] | None:
    """The rigid part of ``skeleton`` that holds its anchor; ``None`` (all keypoints) if none."""
    return next((part for part in skeleton.rigid_parts if skeleton.anchor in part), None)


class MotionPredictor:
    """Every identity's body motion from its recent filtered keypoints, and a calibrated error.

    The 3D filter's per-keypoint velocity follows each keypoint's measurement
    noise (it is tuned to let a keypoint turn fast), so extrapolating it is
    worse than holding the last pose. An animal's body is nearly rigid:
    :meth:`update` fits, per identity, a straight line through each keypoint's
    measured positions of the last ``window_s`` and one rigid motion (a
    translation and a turn, about the world's up axis where known) through
    the slopes of the keypoints of ``body`` (the rigid part of the skeleton
    that holds its anchor); :meth:`predict` moves every keypoint with that
    motion. Keypoints off the body (a pigeon's bobbing head, a mouse's
    whiskers) move with it too: their own motion about the body changes
    faster than a window can follow, so their slope mostly adds noise.

    The expected error is measured, not modelled: each update compares what
    the motions of up to ``calibration_horizon_s`` ago predicted for now with
    the keypoints measured now (:class:`ErrorCalibration`), per keypoint, so
    a head that moves on its own gets its own, larger error. Until a keypoint
    has ``min_residuals`` residuals its expected error is the filter's covariance.
    """

    def __init__(
        self,
        body: Sequence[int] | None = None,
        config: MotionConfig | None = None,
    ) -> None:
        self.config = config or MotionConfig()
        self.body = None if body is None else np.asarray(body, dtype=np.intp)
        self.snapshot: FilterSnapshot | None = None
        self.up: np.ndarray | None = None
        self._history: dict[int, deque[tuple[int, np.ndarray, np.ndarray]]] = {}
        self._motions: dict[int, deque[RigidMotion]] = {}
        self.calibration: ErrorCalibration | None = None
        self._stamp_ns: int | None = None

    def reset(self) -> None:
        """Forget every identity (the calibration stays: it belongs to the rig and the animals)."""
        self.snapshot = None
        self._history.clear()
        self._motions.clear()
        self._stamp_ns = None

    def update(self, snapshot: FilterSnapshot, up: np.ndarray | None = None) -> None:
        """Take the filters after a fusion step (``up``: the world's up axis, if known)."""
        stamp = int(snapshot.stamp_ns.max(initial=0))
        if self._stamp_ns is not None and stamp < self._stamp_ns:
            self.reset()  # the source restarted
        k = snapshot.x.shape[1]
        cfg = self.config
        if self.calibration is None or len(self.calibration.counts()) != k:
            self.calibration = ErrorCalibration(
                k, cfg.calibration_horizon_s, cfg.calibration_bins, cfg.calibration_halflife_s
            )
        elif self._stamp_ns is not None:
            self.calibration.forget((stamp - self._stamp_ns) * 1e-9)
        self._stamp_ns = stamp
        self.snapshot, self.up = snapshot, up
        ids = snapshot.ids.tolist()
        for row, ident in enumerate(ids):
            self._update_identity(snapshot, row, ident)
        for gone in set(self._history) - set(ids):
            del self._history[gone], self._motions[gone]

    def _update_identity(self, snap: FilterSnapshot, row: int, ident: int) -> None:
        cfg = self.config
        t = int(snap.stamp_ns[row])
        x = snap.x[row]
        measured = snap.known[row] & (snap.last_measured_ns[row] == t)
        history = self._history.setdefault(ident, deque())
        motions = self._motions.setdefault(ident, deque())
        if measured.any():
            self._add_residuals(motions, t, x, measured)
            history.append((t, x.copy(), measured))
        while history and t - history[0][0] > cfg.window_s * 1e9:
            history.popleft()
        v = np.full_like(x, np.nan)
        if history:
            times = np.array([h[0] for h in history])
            xs = np.stack([h[1] for h in history])
            seen = np.stack([h[2] for h in history])
            v = keypoint_velocities((times - t) * 1e-9, xs, seen, cfg.min_samples)
            if measured.any() and len(history) >= 3:
                assert self.calibration is not None
                noise = position_noise(times[-3:] * 1e-9, xs[-3:])
                self.calibration.add_noise(np.where(seen[-3:].all(axis=0), noise, np.nan))
        part = np.arange(len(x)) if self.body is None else self.body
        fit = rigid_velocity(x[part], v[part], self.up)
        if fit is None:  # no keypoint with a history yet: the filter's mean velocity
            mean_v = np.nanmean(snap.v[row][part], axis=0) if snap.known[row][part].any() else None
            fit = (
                None
                if mean_v is None
                else (np.nanmean(x[part], axis=0), np.nan_to_num(mean_v), np.zeros(3))
            )
        if fit is not None:
            motions.append(RigidMotion(t, x.copy(), *fit))
        while motions and t - motions[0].stamp_ns > cfg.calibration_horizon_s * 1e9:
            motions.popleft()

    def _add_residuals(
        self, motions: deque[RigidMotion], t: int, x: np.ndarray, measured: np.ndarray
    ) -> None:
        """What the earlier motions predicted for ``t`` against the keypoints measured at ``t``."""
        assert self.calibration is not None
        earlier = [m for m in motions if m.stamp_ns < t]
        if not earlier:
            return
        h = (t - np.array([m.stamp_ns for m in earlier])) * 1e-9
        r2 = np.square(_moved(earlier, h)[0] - x).sum(axis=2)
        self.calibration.add_residuals(h, r2, measured & np.isfinite(r2))

    def expected_variance(self, horizon_s: np.ndarray) -> np.ndarray:
        """``(..., K)`` calibrated expected squared 3D error at ``horizon_s`` ``(...)`` (m^2).

        NaN for keypoints with fewer than ``min_residuals`` residuals yet.
        """
        if self.calibration is None:
            return np.full((*np.shape(horizon_s), 0), np.nan)
        ready = self.calibration.counts() >= self.config.min_residuals
        return np.where(ready, self.calibration.variance(horizon_s), np.nan)

    def predict(self, stamp_ns: int) -> Prediction | None:
        """Every identity of the newest update moved with its body motion to ``stamp_ns``.

        ``None`` before the first update. Keypoints, ages and what the filter
        forgets past ``max_coast_s`` are as :func:`predict_to`; an instant before
        an identity's stamp gives its pose unchanged.
        """
        if self.snapshot is None:
            return None
        snap = self.snapshot
        base = predict_to(snap, stamp_ns)
        x, v = base.keypoints.copy(), base.velocity.copy()
        alive = np.isfinite(x).all(axis=2)
        dt = np.maximum(int(stamp_ns) - snap.stamp_ns, 0) * 1e-9
        rows, current = [], []
        for row, ident in enumerate(snap.ids.tolist()):
            motions = self._motions.get(ident)
            if motions and motions[-1].stamp_ns == snap.stamp_ns[row]:
                rows.append(row)
                current.append(motions[-1])
        if rows:
            at, vel = motions_at(current, dt[rows])
            here = alive[rows, :, None]
            x[rows] = np.where(here, at, np.nan)
            v[rows] = np.where(here, vel, np.nan)
        var = self.expected_variance(dt)
        std = base.position_std
        if var.shape == std.shape:
            std = np.where(np.isfinite(var) & alive, np.sqrt(var / _AXES), std)
        return Prediction(base.stamp_ns, base.ids, x, v, std, base.age_s)
