"""Per-camera 2D detections as numpy arrays: the currency between pose, tracker and fusion."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .keypoints import KEYPOINT_NAMES, Skeleton

TRACK_ID_NONE = -1


@dataclass
class Detections:
    """Detections of one camera image.

    Attributes:
        boxes: ``(N, 4)`` float, ``x1, y1, x2, y2`` in pixels.
        scores: ``(N,)`` float in [0, 1].
        keypoints: ``(N, K, 3)`` float, ``x, y, confidence`` per keypoint in
            the order of ``keypoint_names``; NaN ``x, y`` and confidence 0 where missing.
        track_ids: ``(N,)`` int64, :data:`TRACK_ID_NONE` before tracking.
        confirmed: ``(N,)`` bool, whether the track is confirmed.
        stamp_ns: exposure time of the source image, nanoseconds.
        camera: camera name in the rig calibration.
        frame_id: optical frame of the camera.
        image_size: ``(width, height)`` of the source image in pixels.
        keypoint_names: the keypoints' order (the default skeleton's by default).
        track_boxes: ``(N, 4)`` the box of each detection's track as the tracker's
            filter holds it after this frame, NaN where the tracker gives none (all
            but the paper mode's tracker, :mod:`~muppet3d_ros.core.paper_sort`).
    """

    boxes: np.ndarray
    scores: np.ndarray
    keypoints: np.ndarray
    track_ids: np.ndarray = field(default=None)  # type: ignore[assignment]
    confirmed: np.ndarray = field(default=None)  # type: ignore[assignment]
    stamp_ns: int = 0
    camera: str = ""
    frame_id: str = ""
    image_size: tuple[int, int] = (0, 0)
    keypoint_names: tuple[str, ...] = KEYPOINT_NAMES
    track_boxes: np.ndarray = field(default=None)  # type: ignore[assignment]

    def __post_init__(self) -> None:
        self.boxes = np.asarray(self.boxes, dtype=np.float64).reshape(-1, 4)
        n = len(self.boxes)
        self.scores = np.asarray(self.scores, dtype=np.float64).reshape(n)
        self.keypoints = np.asarray(self.keypoints, dtype=np.float64).reshape(
            n, len(self.keypoint_names), 3
        )
        if self.track_ids is None:
            self.track_ids = np.full(n, TRACK_ID_NONE, dtype=np.int64)
        self.track_ids = np.asarray(self.track_ids, dtype=np.int64).reshape(n)
        if self.confirmed is None:
            self.confirmed = np.zeros(n, dtype=bool)
        self.confirmed = np.asarray(self.confirmed, dtype=bool).reshape(n)
        if self.track_boxes is None:
            self.track_boxes = np.full((n, 4), np.nan)
        self.track_boxes = np.asarray(self.track_boxes, dtype=np.float64).reshape(n, 4)

    def __len__(self) -> int:
        return len(self.boxes)

    @classmethod
    def empty(cls, **meta: object) -> Detections:
        """No detections (a normal frame, not an error)."""
        names = meta.get("keypoint_names", KEYPOINT_NAMES)
        return cls(
            np.zeros((0, 4)),
            np.zeros(0),
            np.zeros((0, len(names), 3)),  # type: ignore[arg-type]
            **meta,  # type: ignore[arg-type]
        )

    def reordered(self, skeleton: Skeleton) -> Detections:
        """These detections with their keypoints in ``skeleton``'s order.

        Raises :class:`~muppet3d_ros.core.keypoints.SkeletonError` where the
        names are not a permutation of the skeleton's.
        """
        index = skeleton.reorder_index(self.keypoint_names)
        out = self.select(slice(None))
        out.keypoints = self.keypoints[:, index]
        out.keypoint_names = skeleton.keypoints
        return out

    def select(self, mask: np.ndarray) -> Detections:
        """The subset selected by a boolean mask or index array, metadata kept."""
        return Detections(
            self.boxes[mask],
            self.scores[mask],
            self.keypoints[mask],
            self.track_ids[mask],
            self.confirmed[mask],
            stamp_ns=self.stamp_ns,
            camera=self.camera,
            frame_id=self.frame_id,
            image_size=self.image_size,
            keypoint_names=self.keypoint_names,
            track_boxes=self.track_boxes[mask],
        )


def box_size(boxes: np.ndarray) -> np.ndarray:
    """``sqrt(w h)`` of boxes ``(..., 4)`` given as ``x1, y1, x2, y2`` (sides at least 1 px).

    The animal's apparent size: costs and errors divided by it mean the same
    near and far and at any image resolution.
    """
    wh = np.maximum(boxes[..., 2:] - boxes[..., :2], 1.0)
    return np.sqrt(wh[..., 0] * wh[..., 1])
