"""SORT multi-object tracking of one camera's detections (Bewley et al. 2016).

Each track is a constant-velocity Kalman filter (``filterpy``) on the box state
``[u, v, s, r, u', v', s']`` (centre, area, aspect ratio and their rates; the
aspect ratio is held constant), with SORT's own noise matrices. Every frame:
predict all tracks, score detections against predictions by IoU, assign
optimally (``scipy.optimize.linear_sum_assignment``) among pairs with IoU at
least ``iou_threshold``, update matched tracks, start a track for every
unmatched detection, and drop tracks unmatched for more than ``max_age``
frames.

Where this differs from the reference implementation (and from the code
behind 3D-MuPPET):

- The output is the input detections themselves (their own boxes, scores and
  keypoints) with ``track_ids`` taken from the assignment, never a track's
  filtered box tied back by nearest coordinates.
- Empty frames are updates like any other: tracks age through them.
- Pairs under the IoU gate are excluded before the assignment rather than
  discarded after it, so a gated-out pair never steals a feasible match.
- Confirmation is sticky: a track is confirmed once it has been matched
  ``min_hits`` frames in a row after its birth (SORT's ``hit_streak``), and
  stays confirmed through later misses; the reference withholds a confirmed
  track again for ``min_hits`` frames after each miss. During the first
  ``min_hits`` frames after start or reset every matched track counts as
  confirmed, as in SORT, so a scene is reported from its first frame.
- IDs are per tracker instance, start at 1, increase and are never reused,
  not even after :meth:`Sort.reset`, so a downstream identity table never
  sees one ID stand for two animals.

Time: the motion model steps once per frame received and ignores the actual
interval between stamps, as SORT does; at a steady camera rate that is exact,
and a dropped frame only makes one prediction step short. ``max_age`` and
``min_hits`` therefore count frames that reached the tracker: a pose node that
skips images under load (depth-1 image queue) or a camera that goes silent
does not age the tracks, and an empty detection message does. Where frames
are skipped, the velocity state is simply per processed frame.
:class:`CameraTracker` uses the stamps to keep the frame sequence sane
(duplicates dropped, time going backwards = a restarted or looping bag = reset).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment

from .detections import Detections
from .keypoints import PIGEON, Skeleton
from .validate import Rejection, validate_detections


@dataclass
class SortConfig:
    """SORT parameters (3D-MuPPET uses ``max_age=10`` and SORT's defaults otherwise).

    Attributes:
        max_age: frames a track survives without a match before it is dropped.
        min_hits: consecutive matches after birth before a track is confirmed.
        iou_threshold: smallest IoU between a detection and a prediction that may match.
        emit_tentative: output detections of tentative tracks (with
            ``confirmed`` False) instead of withholding them.
    """

    max_age: int = 10
    min_hits: int = 3
    iou_threshold: float = 0.3
    emit_tentative: bool = False

    def __post_init__(self) -> None:
        if self.max_age < 0 or self.min_hits < 0:
            raise ValueError(
                f"max_age ({self.max_age}) and min_hits ({self.min_hits}) must be >= 0 frames"
            )
        if not 0.0 <= self.iou_threshold <= 1.0:
            raise ValueError(f"iou_threshold ({self.iou_threshold}) must be in [0, 1]")


def boxes_to_z(boxes: np.ndarray) -> np.ndarray:
    """``(N, 4)`` corners ``x1, y1, x2, y2`` -> ``(N, 4)`` measurements ``u, v, s, r``."""
    w = boxes[:, 2] - boxes[:, 0]
    h = boxes[:, 3] - boxes[:, 1]
    return np.stack([boxes[:, 0] + w / 2.0, boxes[:, 1] + h / 2.0, w * h, w / h], axis=1)


def x_to_boxes(x: np.ndarray) -> np.ndarray:
    """``(N, >=4)`` states ``u, v, s, r, ...`` -> ``(N, 4)`` corners (NaN where ``s * r < 0``)."""
    with np.errstate(invalid="ignore"):
        w = np.sqrt(x[:, 2] * x[:, 3])
        h = x[:, 2] / w
    return np.stack([x[:, 0] - w / 2.0, x[:, 1] - h / 2.0, x[:, 0] + w / 2.0, x[:, 1] + h / 2.0], 1)


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU of every box in ``a`` ``(N, 4)`` with every box in ``b`` ``(M, 4)`` -> ``(N, M)``."""
    a = a[:, None, :]
    b = b[None, :, :]
    iw = np.clip(np.minimum(a[..., 2], b[..., 2]) - np.maximum(a[..., 0], b[..., 0]), 0.0, None)
    ih = np.clip(np.minimum(a[..., 3], b[..., 3]) - np.maximum(a[..., 1], b[..., 1]), 0.0, None)
    inter = iw * ih
    area_a = (a[..., 2] - a[..., 0]) * (a[..., 3] - a[..., 1])
    area_b = (b[..., 2] - b[..., 0]) * (b[..., 3] - b[..., 1])
    with np.errstate(invalid="ignore", divide="ignore"):
        iou = inter / (area_a + area_b - inter)
    return np.nan_to_num(iou, nan=0.0)


def associate(ious: np.ndarray, threshold: float) -> np.ndarray:
    """Maximum-total-IoU assignment among pairs with IoU >= ``threshold``.

    Returns ``(P, 2)`` index pairs ``(row, column)`` into ``ious``.
    """
    if min(ious.shape, default=0) == 0:
        return np.zeros((0, 2), dtype=np.intp)
    feasible = ious >= threshold
    rows, cols = linear_sum_assignment(np.where(feasible, -ious, 0.0))
    keep = feasible[rows, cols]
    return np.stack([rows[keep], cols[keep]], axis=1)


class _Track:
    """One SORT track: a filterpy Kalman filter plus its bookkeeping."""

    F = np.array(
        [
            [1, 0, 0, 0, 1, 0, 0],
            [0, 1, 0, 0, 0, 1, 0],
            [0, 0, 1, 0, 0, 0, 1],
            [0, 0, 0, 1, 0, 0, 0],
            [0, 0, 0, 0, 1, 0, 0],
            [0, 0, 0, 0, 0, 1, 0],
            [0, 0, 0, 0, 0, 0, 1],
        ],
        dtype=np.float64,
    )
    H = np.eye(4, 7)

    def __init__(self, z: np.ndarray, track_id: int, min_hits: int) -> None:
        kf = KalmanFilter(dim_x=7, dim_z=4)
        kf.F = self.F.copy()
        kf.H = self.H.copy()
        # Noise exactly as Bewley's sort.py.
        kf.R[2:, 2:] *= 10.0
        kf.P[4:, 4:] *= 1000.0  # unobserved initial velocities
        kf.P *= 10.0
        kf.Q[-1, -1] *= 0.01
        kf.Q[4:, 4:] *= 0.01
        kf.x[:4, 0] = z
        self.kf = kf
        self.id = track_id
        self.time_since_update = 0
        self.hit_streak = 0
        self.confirmed = min_hits <= 0

    def predict(self) -> np.ndarray:
        """Advance one frame; returns the predicted state ``(7,)``."""
        if self.kf.x[6, 0] + self.kf.x[2, 0] <= 0.0:
            # An area about to turn negative: stop shrinking rather than invert the box.
            self.kf.x[6, 0] = 0.0
        self.kf.predict()
        if self.time_since_update > 0:
            self.hit_streak = 0
        self.time_since_update += 1
        return self.kf.x[:, 0]

    def update(self, z: np.ndarray, min_hits: int) -> None:
        self.kf.update(z)
        self.time_since_update = 0
        self.hit_streak += 1
        self.confirmed = self.confirmed or self.hit_streak >= min_hits


class Sort:
    """SORT tracker for one camera (see the module docstring for the algorithm)."""

    def __init__(self, config: SortConfig | None = None) -> None:
        self.config = config or SortConfig()
        self._tracks: list[_Track] = []
        self._next_id = 1
        self.frame_count = 0

    @property
    def num_tracks(self) -> int:
        """Live tracks, tentative ones included."""
        return len(self._tracks)

    def reset(self) -> None:
        """Forget all tracks and restart the frame count; IDs keep increasing."""
        self._tracks = []
        self.frame_count = 0

    def _step(
        self, boxes: np.ndarray, pair: Callable[[np.ndarray, float], np.ndarray]
    ) -> np.ndarray:
        """One frame: every track predicted (those gone non-finite dropped), ``boxes``
        paired with them by ``pair`` on IoU, the pairs updated and a track started for
        every unpaired box; returns each box's track index."""
        cfg = self.config
        self.frame_count += 1
        predicted = np.array([t.predict() for t in self._tracks]).reshape(-1, 7)
        alive = np.isfinite(predicted[:, :4]).all(axis=1)
        if not alive.all():
            self._tracks = [t for t, ok in zip(self._tracks, alive, strict=True) if ok]
            predicted = predicted[alive]
        z = boxes_to_z(boxes)
        pairs = pair(iou_matrix(boxes, x_to_boxes(predicted)), cfg.iou_threshold)
        track_of = np.full(len(boxes), -1, dtype=np.intp)
        track_of[pairs[:, 0]] = pairs[:, 1]
        for d, t in pairs:
            self._tracks[t].update(z[d], cfg.min_hits)
        for d in np.flatnonzero(track_of < 0):
            track_of[d] = len(self._tracks)
            self._tracks.append(_Track(z[d], self._next_id, cfg.min_hits))
            self._next_id += 1
        return track_of

    def update(self, det: Detections) -> Detections:
        """Track one frame of valid detections (see :func:`validate_detections`).

        Returns the detections of confirmed tracks (and, with
        ``emit_tentative``, of tentative ones), in input order, with
        ``track_ids`` and ``confirmed`` set; the rest of each detection is
        passed through untouched.
        """
        cfg = self.config
        track_of = self._step(det.boxes, associate)
        ids = np.array([self._tracks[t].id for t in track_of], dtype=np.int64)
        warm_up = self.frame_count <= cfg.min_hits
        confirmed = np.array([self._tracks[t].confirmed or warm_up for t in track_of], dtype=bool)
        self._tracks = [t for t in self._tracks if t.time_since_update <= cfg.max_age]

        out = det.select(slice(None))
        out.track_ids = ids
        out.confirmed = confirmed
        return out if cfg.emit_tentative else out.select(confirmed)


@dataclass
class TrackStep:
    """What :meth:`CameraTracker.step` made of one message.

    Attributes:
        tracks: tracked detections, or None when the frame was dropped as a duplicate.
        rejected: detections refused by validation (not tracked).
        reset: the stamp went backwards and the tracker was reset before this frame.
        duplicate: the stamp equalled the previous one; the frame was dropped.
    """

    tracks: Detections | None
    rejected: list[Rejection] = field(default_factory=list)
    reset: bool = False
    duplicate: bool = False


class CameraTracker:
    """SORT behind input validation and stamp checks: the whole per-camera tracking stage.

    Detections are validated against ``skeleton``'s keypoint order.
    """

    def __init__(self, config: SortConfig | None = None, skeleton: Skeleton = PIGEON) -> None:
        self.sort = Sort(config)
        self.skeleton = skeleton
        self.last_stamp_ns: int | None = None

    @property
    def config(self) -> SortConfig:
        return self.sort.config

    @config.setter
    def config(self, config: SortConfig) -> None:
        """Thresholds take effect from the next frame; live tracks are kept."""
        self.sort.config = config

    def reset(self) -> None:
        """Forget tracks and the last stamp; IDs keep increasing."""
        self.sort.reset()
        self.last_stamp_ns = None

    def step(self, det: Detections) -> TrackStep:
        """Validate, check the stamp and track one frame."""
        was_reset = False
        if self.last_stamp_ns is not None:
            if det.stamp_ns == self.last_stamp_ns:
                return TrackStep(None, duplicate=True)
            if det.stamp_ns < self.last_stamp_ns:
                self.sort.reset()
                was_reset = True
        self.last_stamp_ns = det.stamp_ns
        valid, rejected = validate_detections(det, self.skeleton.keypoints)
        return TrackStep(self.sort.update(valid), rejected, reset=was_reset)
