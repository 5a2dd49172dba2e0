"""2D pose predictions of one camera as arrays, whatever tool made them.

:class:`Predictions` holds every frame a file has, each with up to ``N``
instances (animals) of ``K`` named keypoints. Readers (:mod:`.sleap`,
:mod:`.dlc`, :mod:`.deepfly3d`) fill it in the file's own keypoint order;
:meth:`Predictions.in_skeleton` puts it into a skeleton's order, and
:meth:`Predictions.detections` gives one frame as the pipeline's
:class:`~muppet3d_ros.core.detections.Detections`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muppet3d_ros.core.camera import Camera
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import Skeleton, SkeletonError
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.sim.sequence import boxes_from_keypoints


@dataclass
class Predictions:
    """Predicted (or hand-labelled) 2D keypoints of one camera.

    Attributes:
        keypoint_names: ``(K,)`` names in the order of the arrays.
        frames: ``(F,)`` video frame index of each row, ascending, each once.
        points: ``(F, N, K, 2)`` pixels ``x, y`` in the distorted image, NaN where missing.
        confidence: ``(F, N, K)`` in [0, 1]; 0 where missing.
        source: the file, for messages.
    """

    keypoint_names: tuple[str, ...]
    frames: np.ndarray
    points: np.ndarray
    confidence: np.ndarray
    source: str

    def __post_init__(self) -> None:
        self.keypoint_names = tuple(self.keypoint_names)
        self.frames = np.asarray(self.frames, dtype=np.int64)
        F, K = len(self.frames), len(self.keypoint_names)
        self.points = np.asarray(self.points, dtype=np.float64).reshape(F, -1, K, 2)
        missing = ~np.isfinite(self.points).all(axis=-1)
        self.points[missing] = np.nan
        # Peak values of heatmap models overshoot 1 a little; a message's confidence is in [0, 1].
        conf = np.clip(np.asarray(self.confidence, dtype=np.float64), 0.0, 1.0)
        self.confidence = np.where(missing, 0.0, np.nan_to_num(conf.reshape(missing.shape)))
        if len(np.unique(self.frames)) != F or np.any(np.diff(self.frames) < 0):
            raise InputError(f"{self.source}: frame indices are not ascending and unique")

    @property
    def frame_count(self) -> int:
        """Frames the predictions cover: the last predicted frame's index + 1 (0 when empty)."""
        return int(self.frames[-1]) + 1 if len(self.frames) else 0

    def in_skeleton(self, skeleton: Skeleton) -> Predictions:
        """These predictions with their keypoints in ``skeleton``'s order.

        Raises:
            InputError: the file's keypoint names are not the skeleton's (both lists named).
        """
        try:
            index = skeleton.reorder_index(self.keypoint_names)
        except SkeletonError as exc:
            raise InputError(
                f"{self.source}: keypoint names {list(self.keypoint_names)} do not match skeleton "
                f"{skeleton.name!r} {list(skeleton.keypoints)} ({exc}); choose the skeleton the "
                "predictions were made with (--skeleton NAME or a skeleton YAML file)"
            ) from None
        return Predictions(
            skeleton.keypoints,
            self.frames,
            self.points[:, :, index],
            self.confidence[:, :, index],
            self.source,
        )

    def detections(self, frame: int, camera: Camera, stamp_ns: int) -> Detections:
        """The instances of video frame ``frame`` as detections of ``camera``.

        An instance without any keypoint is left out; a frame the file does not
        hold has none. Boxes are the keypoints' extent grown by a margin, as the
        simulator's ground truth; the score is the mean confidence of the
        instance's keypoints (SLEAP's instance score is a sum over the skeleton's
        edges and DLC has none, so neither is a probability).
        """
        row = np.searchsorted(self.frames, frame)
        if row < len(self.frames) and self.frames[row] == frame:
            xy, conf = self.points[row], self.confidence[row]
        else:
            xy = np.zeros((0, len(self.keypoint_names), 2))
            conf = np.zeros((0, len(self.keypoint_names)))
        seen = np.isfinite(xy[..., 0])
        keep = seen.any(axis=1)
        xy, conf, seen = xy[keep], conf[keep], seen[keep]
        boxes = boxes_from_keypoints(xy, seen, camera.width, camera.height)
        scores = (conf * seen).sum(axis=1) / np.maximum(seen.sum(axis=1), 1)
        return Detections(
            boxes,
            scores,
            np.concatenate([xy, conf[..., None]], axis=-1),
            stamp_ns=stamp_ns,
            camera=camera.name,
            frame_id=camera.frame_id,
            image_size=(camera.width, camera.height),
            keypoint_names=self.keypoint_names,
        )
