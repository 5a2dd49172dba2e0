"""Checks of a calibration against the data: how far each camera's views land from the others'.

A calibration can pass every check of the file
(:mod:`muppet3d_ros.core.calibration_health`) and still be wrong: a camera
moved after calibrating, or carries another camera's extrinsics. Then its
views of the animals do not meet the rays of the other cameras.
:class:`ViewConsistency` measures that, frame set by frame set, without being
told which camera is wrong:

1. Per frame set, every pair of cameras triangulates every keypoint both see
   (the midpoint of the two rays, closed form, all pairs and keypoints at
   once) and is scored over all cameras by how far their views land from its
   points (MSAC: each camera's median error over the keypoints, in box
   sizes, truncated at :attr:`ViewConsistencyConfig.agree_box`). The cameras
   within that bound of the best pair's points are the frame set's agreeing
   cameras.
2. Each camera's landing error is its views' distance from the points of the
   pairs of *other* agreeing cameras (out of sample: no fit has absorbed the
   camera's own error), the median over those pairs and the keypoints, in
   pixels and in box sizes (the diagonal of the box around the animal's
   visible keypoints in that view, so that near and far, large and small
   images compare).
3. Each camera keeps its last :attr:`~ViewConsistencyConfig.window` frame
   sets' figures (bounded memory); their median, over the median of the
   other cameras' medians, is its score. A camera whose score reaches
   :attr:`~ViewConsistencyConfig.flag_ratio` over at least
   :attr:`~ViewConsistencyConfig.min_frames` frame sets is flagged, and stays
   so until its score falls to :attr:`~ViewConsistencyConfig.clear_ratio`
   (hysteresis, so it does not flicker).
4. :meth:`ViewConsistency.fit_px` says how well the agreeing cameras fit
   together: :func:`~muppet3d_ros.core.triangulation.triangulate_dlt` of each
   frame set's agreeing views (the 3D they agree on), reprojected into them
   (in sample). The judgement does not need it and one DLT costs as much as
   the rest of a frame set's check, so it is computed on demand, for the
   window's frame sets in one call, rather than in every update.

A camera is judged against the others, so at least three cameras must see
the animals, and most of them must be right: a rig where half the cameras
are wrong has no majority to agree on.
"""

from __future__ import annotations

from collections import Counter, deque
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from muppet3d_ros.core.camera import Rig, closest_approach
from muppet3d_ros.core.triangulation import triangulate_dlt


@dataclass
class ViewConsistencyConfig:
    """Parameters of :class:`ViewConsistency`.

    Attributes:
        window: frame sets each camera's running figures cover.
        min_frames: frame sets with a figure a camera needs before it is judged.
        agree_box: largest median landing error, in box sizes, of a camera that
            agrees with a frame set's best pair. Good views of a mouse
            (sleap-anipose's minimal session) land 0.03-0.06 box sizes from the
            others' points, a camera carrying another's extrinsics 0.4.
        flag_ratio: score (the camera's running median over the others') at
            which a camera is flagged.
        clear_ratio: score at or below which a flagged camera is cleared, and
            an unflagged one keeps weight 1; between the two an unflagged
            camera's weight falls linearly to 0.
        floor_box: the least reference figure (box sizes) a score is taken
            against, so that cameras of a near-perfect rig are not flagged for
            differences in noise far below any keypoint's accuracy.
        min_points: keypoints a camera must share with a pair's points in a
            frame set for a figure.
        interval: the fusion checks every this many frame sets (the check
            costs about half a fusion step; a camera's calibration does not
            change from one frame to the next).
    """

    window: int = 100
    min_frames: int = 20
    agree_box: float = 0.15
    flag_ratio: float = 3.0
    clear_ratio: float = 2.0
    floor_box: float = 0.02
    min_points: int = 3
    interval: int = 3

    def __post_init__(self) -> None:
        problems = []
        if self.window < 1:
            problems.append(f"window={self.window} must be >= 1")
        if not 1 <= self.min_frames <= self.window:
            problems.append(f"min_frames={self.min_frames} must lie in 1..window ({self.window})")
        if not self.agree_box > 0:
            problems.append(f"agree_box={self.agree_box} must be > 0")
        if not 1 <= self.clear_ratio < self.flag_ratio:
            problems.append(
                f"clear_ratio={self.clear_ratio} and flag_ratio={self.flag_ratio} need "
                "1 <= clear_ratio < flag_ratio"
            )
        if not self.floor_box > 0:
            problems.append(f"floor_box={self.floor_box} must be > 0")
        if self.min_points < 1:
            problems.append(f"min_points={self.min_points} must be >= 1")
        if self.interval < 1:
            problems.append(f"interval={self.interval} must be >= 1")
        if problems:
            raise ValueError("ViewConsistencyConfig: " + "; ".join(problems))


@dataclass(frozen=True)
class FrameConsistency:
    """What one frame set said, per camera (``C``); NaN where a camera had no figure.

    Attributes:
        agreeing: ``(C,)`` the cameras within ``agree_box`` of the best pair.
        error_px: ``(C,)`` median distance of the camera's views from the points
            of the pairs of other agreeing cameras, pixels.
        error_box: ``(C,)`` the same in box sizes.
    """

    agreeing: np.ndarray
    error_px: np.ndarray
    error_box: np.ndarray


@cache
def _pairs(num_cameras: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Both cameras ``a``, ``b`` of every pair and its ``(Pairs, C)`` membership, read-only."""
    a, b = np.triu_indices(num_cameras, k=1)
    members = np.zeros((len(a), num_cameras), bool)
    members[np.arange(len(a)), a] = True
    members[np.arange(len(a)), b] = True
    for arr in (a, b, members):
        arr.flags.writeable = False
    return a, b, members


def _box_sizes(pixels: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """``(C, M)`` diagonal of the box around each animal's keypoints; NaN with under two seen.

    ``pixels (C, M, K, 2)`` are NaN where not ``seen``; fmin and fmax skip them.
    """
    extent = np.fmax.reduce(pixels, axis=2) - np.fmin.reduce(pixels, axis=2)
    size = np.hypot(extent[..., 0], extent[..., 1])
    return np.where((seen.sum(axis=2) >= 2) & (size > 0), size, np.nan)


def _view_errors(rig: Rig, points: np.ndarray, px: np.ndarray, seen: np.ndarray) -> np.ndarray:
    """Pixel distances ``(C, ..., P)`` of the views ``px (C, P, 2)`` from ``points (..., P, 3)``.

    NaN where the camera has no view or there is no point; inf where the point
    is behind the camera that saw it (as wrong as a view can be).
    """
    lead = (1,) * (points.ndim - 2)  # the points' leading axes, for broadcasting
    C, P = seen.shape
    err = rig.reprojection_errors(points, px.reshape(C, *lead, P, 2))
    return np.where(seen.reshape(C, *lead, P) & np.isfinite(points[..., 0]), err, np.nan)


def _medians(err: np.ndarray, min_points: int) -> np.ndarray:
    """Median over the last axis of the non-NaN entries; NaN with fewer than ``min_points``.

    By one sort (NaN sorts last, after inf): ``np.nanmedian`` goes slice by
    slice on arrays this small and costs ten times as much.
    """
    rows = err.reshape(-1, err.shape[-1])
    n = rows.shape[1] - np.isnan(rows).sum(axis=1)
    ordered = np.sort(rows, axis=1)
    r = np.arange(len(rows))
    with np.errstate(invalid="ignore"):
        med = 0.5 * (ordered[r, np.maximum(n - 1, 0) // 2] + ordered[r, n // 2])
    return np.where(n >= min_points, med, np.nan).reshape(err.shape[:-1])


class ViewConsistency:
    """Per camera, how far its views land from the 3D the other cameras agree on.

    See the module docstring for the method. How the fusion calls it, once per
    frame set, after the views are bound to animals and before triangulating::

        check = ViewConsistency(rig.names)      # with the fusion; anew for a new rig
        ...
        check.update(rig, pixels, visible)      # every frame set
        confidence = confidence * check.weights[:, None, None]
        result = triangulate(rig, pixels, confidence)
        ...
        health = check.summary()                # per camera, for diagnostics

    where ``pixels (C, M, K, 2)`` are, for the ``M`` animals of the frame set,
    the keypoints of the detection bound to each animal in each of the ``C``
    cameras (rig order), distorted pixels, NaN where no detection is bound or
    the keypoint is missing, and ``visible (C, M, K)`` says which to trust
    (e.g. confidence above the fusion's threshold). Only the cross-view
    binding is needed, not the 3D: the check triangulates for itself. Every
    camera's bound views go in, a flagged camera's too, so that one that
    comes right again is cleared. The arrays are copied where kept.

    :attr:`weights` ``(C,)`` in [0, 1] is what each camera's views are worth
    to the triangulation: 1 for a camera consistent with the others (and for
    any camera until it has :attr:`ViewConsistencyConfig.min_frames` frame
    sets of figures), 0 for a flagged one, whose views should be left out of
    the triangulation (it may still be used to bind identities), and in
    between for a camera that disagrees more than ``clear_ratio`` times the
    others but has not reached ``flag_ratio``. Multiplying them into the
    views' weights changes nothing while every camera is consistent.
    :meth:`summary` says per camera why, for logs and diagnostics.
    """

    def __init__(self, camera_names: Sequence[str], config: ViewConsistencyConfig | None = None):
        self.camera_names = list(camera_names)
        self.config = config if config is not None else ViewConsistencyConfig()
        C, W = len(self.camera_names), self.config.window
        self.frame_sets = 0
        self.without_consensus = 0
        # Ring buffers of each camera's last W frame sets with a figure; NaN = empty slot.
        self._error_px = np.full((C, W), np.nan)
        self._error_box = np.full((C, W), np.nan)
        self._agreed = np.zeros((C, W), bool)
        self._partners = np.zeros((C, W), np.int64)  # bit i: judged against camera i
        self._count = np.zeros(C, np.int64)
        self._next = np.zeros(C, np.int64)
        # The agreeing views of the last W frame sets with a consensus, for the joint fit:
        # undistorted and distorted pixels (C, P, 2) and which views agreed (C, P).
        self._views: deque[tuple[np.ndarray, np.ndarray, np.ndarray]] = deque(maxlen=W)
        self._rig: Rig | None = None
        self._flagged = np.zeros(C, bool)
        self._weights = np.ones(C)
        self._scores = np.full(C, np.nan)
        self._reference = np.full(C, np.nan)

    @property
    def weights(self) -> np.ndarray:
        """``(C,)`` in [0, 1]: 1 consistent, 0 leave out (see the class docstring)."""
        return self._weights.copy()

    @property
    def flagged(self) -> list[str]:
        """Names of the cameras flagged now."""
        return [n for n, f in zip(self.camera_names, self._flagged, strict=True) if f]

    def update(self, rig: Rig, pixels: np.ndarray, visible: np.ndarray) -> FrameConsistency:
        """Take one frame set's bound views into account (see the class docstring).

        Raises:
            ValueError: the rig's cameras are not ``camera_names`` in order, or
                the shapes do not fit it.
        """
        if rig.names != self.camera_names:
            raise ValueError(
                f"ViewConsistency was made for cameras {self.camera_names} and got a rig of "
                f"{rig.names}; make a new one when the rig changes"
            )
        C = len(rig)
        px = np.array(pixels, dtype=np.float64)  # a copy: views of it are kept
        vis = np.asarray(visible, dtype=bool)
        if px.ndim != 4 or px.shape[0] != C or px.shape[-1] != 2 or vis.shape != px.shape[:3]:
            raise ValueError(
                f"pixels {px.shape} and visible {vis.shape} must be (C, M, K, 2) and (C, M, K) "
                f"with C = {C} cameras in rig order"
            )
        self.frame_sets += 1
        self._rig = rig
        nan = np.full(C, np.nan)
        frame = FrameConsistency(np.zeros(C, bool), nan, nan.copy())
        seen = vis & np.isfinite(px).all(axis=-1)
        if C < 3 or not seen.any():
            return frame
        px[~seen] = np.nan
        box = np.broadcast_to(_box_sizes(px, seen)[..., None], seen.shape).reshape(C, -1)
        px = px.reshape(C, -1, 2)
        seen = seen.reshape(C, -1)
        cfg = self.config
        xy = rig.undistort(px)
        arrays = rig.arrays
        # World directions R^T [x, y, 1] of every view's ray, and every pair's midpoints.
        rays = xy @ arrays.R[:, :2, :] + arrays.R[:, None, 2, :]
        a, b, members = _pairs(C)
        centres = arrays.centers[:, None, :]
        near_a, near_b, _, _ = closest_approach(centres[a], rays[a], centres[b], rays[b])
        err = _view_errors(rig, 0.5 * (near_a + near_b), px, seen)  # (C, Pairs, P)
        err_box = err / box[:, None]
        fit = _medians(err_box, cfg.min_points)  # (C, Pairs)
        clipped = np.minimum(np.nan_to_num(fit, nan=cfg.agree_box), cfg.agree_box)
        best = int((clipped * clipped).sum(axis=0).argmin())
        agreeing = fit[:, best] <= cfg.agree_box
        if agreeing.sum() < 2:
            self.without_consensus += 1
            return frame
        # Each camera against the pairs of agreeing cameras it is not part of.
        others = (members[:, agreeing].sum(axis=1) == 2)[None, :] & ~members.T  # (C, Pairs)
        landing = np.where(others[..., None], np.stack([err, err_box]), np.nan)
        error_px, error_box = _medians(landing.reshape(2, C, -1), cfg.min_points)
        self._views.append((xy, px, seen & agreeing[:, None]))
        self._remember(agreeing, error_px, error_box)
        self._judge()
        return FrameConsistency(agreeing, error_px, error_box)

    def _remember(self, agreeing: np.ndarray, error_px: np.ndarray, error_box: np.ndarray) -> None:
        """Write the frame set's figures into the ring buffers of the cameras that have one."""
        cams = np.flatnonzero(np.isfinite(error_box))
        slot = self._next[cams]
        self._error_px[cams, slot] = error_px[cams]
        self._error_box[cams, slot] = error_box[cams]
        self._agreed[cams, slot] = agreeing[cams]
        bits = 1 << np.arange(len(agreeing))
        self._partners[cams, slot] = int(bits[agreeing].sum()) & ~bits[cams]
        self._next[cams] = (slot + 1) % self.config.window
        self._count[cams] = np.minimum(self._count[cams] + 1, self.config.window)

    def _judge(self) -> None:
        """Scores, flags (with hysteresis) and weights from the running figures."""
        cfg = self.config
        C = len(self._count)
        running = _medians(self._error_box, 1)
        judged = self._count >= cfg.min_frames
        # Row c: the running figures of the judged cameras other than c.
        of_others = np.where(judged[None, :] & ~np.eye(C, dtype=bool), running[None, :], np.nan)
        self._reference = _medians(of_others, 1)
        score = running / np.fmax(self._reference, cfg.floor_box)  # fmax: NaN -> the floor
        self._scores = np.where(judged, score, np.nan)
        self._flagged = judged & np.where(
            self._flagged, score > cfg.clear_ratio, score >= cfg.flag_ratio
        )
        falling = (cfg.flag_ratio - score) / (cfg.flag_ratio - cfg.clear_ratio)
        self._weights = np.where(
            self._flagged, 0.0, np.where(judged, np.clip(falling, 0.0, 1.0), 1.0)
        )

    def fit_px(self) -> dict[str, float]:
        """Per camera, the median pixel error of its agreeing views against the joint DLT.

        Over the agreeing views of the window's frame sets (NaN for a camera
        never among the agreeing ones), in sample: the figure a triangulation
        of the agreeing cameras alone reports. One DLT of every such view, so
        it is for reports and diagnostics at a low rate, not every frame set.
        """
        C = len(self.camera_names)
        fit = np.full(C, np.nan)
        if self._rig is not None and self._views:
            xy, px, used = (np.concatenate(p, axis=1) for p in zip(*self._views, strict=True))
            joint = triangulate_dlt(self._rig.extrinsics, xy, used.astype(np.float64))
            fit = _medians(_view_errors(self._rig, joint, px, used), 1)
        return dict(zip(self.camera_names, fit.tolist(), strict=True))

    def summary(self) -> dict[str, dict[str, object]]:
        """Per camera: running medians, frame sets, flag, weight and the reason in words.

        Keys: ``error_px`` and ``error_box`` (median landing error over the
        window), ``frames`` (frame sets with a figure in the window),
        ``agreeing`` (the fraction of them in which the camera was among the
        agreeing cameras), ``score``, ``flagged``, ``weight`` and ``reason``.
        Cheap enough for every frame set.
        """
        cfg = self.config
        error_px = _medians(self._error_px, 1)
        error_box = _medians(self._error_box, 1)
        out: dict[str, dict[str, object]] = {}
        for c, name in enumerate(self.camera_names):
            n = int(self._count[c])
            agreed = float(self._agreed[c, :n].mean()) if n else np.nan
            px, box, score = float(error_px[c]), float(error_box[c]), float(self._scores[c])
            if len(self.camera_names) < 3:
                reason = "not judged: a camera is judged against at least two others"
            elif n < cfg.min_frames:
                reason = (
                    f"not judged yet: {n} of the {cfg.min_frames} frame sets with a figure it "
                    f"needs ({self.frame_sets} seen, {self.without_consensus} without two "
                    "cameras that agree)"
                )
            else:
                partners = Counter(self._partners[c, :n].tolist()).most_common(1)[0][0]
                who = ", ".join(m for i, m in enumerate(self.camera_names) if partners >> i & 1)
                ref = self._reference[c]
                ref_text = f"the others' {ref:.3f}" if np.isfinite(ref) else "no other's figure"
                lands = (
                    f"its views land {px:.1f} px ({box:.3f} box sizes) median from what {who} "
                    f"triangulate, {score:.1f}x {ref_text}, over {n} frame sets, agreeing in "
                    f"{agreed:.0%} of them"
                )
                if self._flagged[c]:
                    reason = (
                        f"flagged: {lands}; its calibration does not fit the other cameras' "
                        "(moved since calibrating, or another camera's extrinsics): recalibrate "
                        "it; weight 0 until its views agree again"
                    )
                elif self._weights[c] < 1:
                    reason = (
                        f"suspect: {lands}; down-weighted to {self._weights[c]:.2f}, flagged at "
                        f"{cfg.flag_ratio:g}x"
                    )
                else:
                    reason = f"consistent: {lands}"
            out[name] = {
                "error_px": px,
                "error_box": box,
                "frames": n,
                "agreeing": agreed,
                "score": score,
                "flagged": bool(self._flagged[c]),
                "weight": float(self._weights[c]),
                "reason": reason,
            }
        return out
