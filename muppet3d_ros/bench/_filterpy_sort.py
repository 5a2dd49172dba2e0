"""The textbook SORT (Bewley et al. 2016): one filterpy Kalman filter per track, in a loop.

The tracker bench's peer, timed in the same run on the same frames as our
:class:`~muppet3d_ros.core.sort.Sort`. It follows the structure of the
reference implementation (a filter object per track, predicted and updated one
by one; an IoU matrix and a Hungarian assignment per frame) with its
parameters: constant-velocity state ``(u, v, s, r, du, dv, ds)``, ``max_age``
1, ``min_hits`` 3, IoU threshold 0.3.
"""

from __future__ import annotations

import numpy as np
from filterpy.kalman import KalmanFilter
from scipy.optimize import linear_sum_assignment


def _to_z(box: np.ndarray) -> np.ndarray:
    w, h = box[2] - box[0], box[3] - box[1]
    return np.array([box[0] + w / 2, box[1] + h / 2, w * h, w / h])


def _to_box(x: np.ndarray) -> np.ndarray:
    w = np.sqrt(max(x[2] * x[3], 0.0))
    h = x[2] / w if w > 0 else 0.0
    return np.array([x[0] - w / 2, x[1] - h / 2, x[0] + w / 2, x[1] + h / 2])


class _Track:
    def __init__(self, box: np.ndarray, track_id: int):
        kf = KalmanFilter(dim_x=7, dim_z=4)
        kf.F = np.eye(7) + np.eye(7, k=4)
        kf.H = np.eye(4, 7)
        kf.R[2:, 2:] *= 10.0
        kf.P[4:, 4:] *= 1000.0  # unobserved velocities: high uncertainty
        kf.P *= 10.0
        kf.Q[-1, -1] *= 0.01
        kf.Q[4:, 4:] *= 0.01
        kf.x[:4, 0] = _to_z(box)
        self.kf, self.id = kf, track_id
        self.time_since_update = 0
        self.hit_streak = 0

    def predict(self) -> np.ndarray:
        if self.kf.x[6, 0] + self.kf.x[2, 0] <= 0:
            self.kf.x[6, 0] = 0.0
        self.kf.predict()
        if self.time_since_update > 0:
            self.hit_streak = 0
        self.time_since_update += 1
        return _to_box(self.kf.x[:, 0])

    def update(self, box: np.ndarray) -> None:
        self.time_since_update = 0
        self.hit_streak += 1
        self.kf.update(_to_z(box))


def _iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    x1 = np.maximum(a[:, None, 0], b[None, :, 0])
    y1 = np.maximum(a[:, None, 1], b[None, :, 1])
    x2 = np.minimum(a[:, None, 2], b[None, :, 2])
    y2 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(x2 - x1, 0, None) * np.clip(y2 - y1, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    return inter / (area_a[:, None] + area_b[None, :] - inter)


class FilterpySort:
    """Per-track SORT; :meth:`update` takes ``(N, 4)`` boxes and returns ``(M, 5)`` tracks."""

    def __init__(self, max_age: int = 1, min_hits: int = 3, iou_threshold: float = 0.3):
        self.max_age, self.min_hits, self.iou_threshold = max_age, min_hits, iou_threshold
        self.tracks: list[_Track] = []
        self.frame_count = 0
        self._next_id = 1

    def update(self, boxes: np.ndarray) -> np.ndarray:
        self.frame_count += 1
        predicted = np.array([t.predict() for t in self.tracks]).reshape(-1, 4)
        keep = np.isfinite(predicted).all(axis=1)
        self.tracks = [t for t, k in zip(self.tracks, keep, strict=True) if k]
        predicted = predicted[keep]
        matched_det, matched_trk = np.zeros(0, int), np.zeros(0, int)
        if len(boxes) and len(predicted):
            iou = _iou(boxes, predicted)
            rows, cols = linear_sum_assignment(-iou)
            good = iou[rows, cols] >= self.iou_threshold
            matched_det, matched_trk = rows[good], cols[good]
        for d, t in zip(matched_det, matched_trk, strict=True):
            self.tracks[t].update(boxes[d])
        for d in sorted(set(range(len(boxes))) - set(matched_det.tolist())):
            self.tracks.append(_Track(boxes[d], self._next_id))
            self._next_id += 1
        out = []
        for t in self.tracks:
            if t.time_since_update < 1 and (
                t.hit_streak >= self.min_hits or self.frame_count <= self.min_hits
            ):
                out.append([*_to_box(t.kf.x[:, 0]), t.id])
        self.tracks = [t for t in self.tracks if t.time_since_update <= self.max_age]
        return np.array(out).reshape(-1, 5)
