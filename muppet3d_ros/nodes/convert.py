"""Conversion between ``muppet3d_ros/Detection2DArray`` and :class:`Detections`.

A message declares its keypoint order (``keypoint_names``); the detections come
out in the order of the receiving node's skeleton. Structural problems (a
keypoint count that disagrees with the declared order, an undeclared order, or
names that are not the skeleton's) are reported as :class:`Rejection`\\ s naming
the field; the detections that are fine are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache

import numpy as np
from std_msgs.msg import Header

from muppet3d_ros.msg import Detection2D, Detection2DArray, Keypoint2D

from ..core.detections import Detections
from ..core.keypoints import PIGEON, Skeleton, SkeletonError
from .common import stamp_to_ns

#: Rejection reasons, as the nodes count them (``rejected/<reason>``).
KEYPOINT_NAMES_MISMATCH = "keypoint_names"
STRUCTURE = "structure"


@dataclass(frozen=True)
class Rejection:
    """Detections of one message left out, and why (``str()`` is the log line)."""

    reason: str  # KEYPOINT_NAMES_MISMATCH or STRUCTURE
    text: str
    detections: int = 1

    def __str__(self) -> str:
        return self.text


@lru_cache(maxsize=64)
def _order(skeleton: Skeleton, names: tuple[str, ...]) -> np.ndarray | None:
    """``skeleton.reorder_index(names)``, None where it is the identity (the common case)."""
    index = skeleton.reorder_index(names)
    return None if names == skeleton.keypoints else index


def detections_from_msg(
    msg: Detection2DArray, skeleton: Skeleton = PIGEON
) -> tuple[Detections, list[Rejection]]:
    """The detections of ``msg`` in ``skeleton``'s keypoint order, and what was rejected and why."""
    meta = {
        "stamp_ns": stamp_to_ns(msg.header.stamp),
        "camera": msg.camera_name,
        "frame_id": msg.header.frame_id,
        "image_size": (int(msg.image_width), int(msg.image_height)),
        "keypoint_names": skeleton.keypoints,
    }
    where = f"camera {msg.camera_name!r} stamp {meta['stamp_ns']}"
    names = tuple(msg.keypoint_names)
    n = len(msg.detections)
    if not names:
        if not n:
            return Detections.empty(**meta), []
        return Detections.empty(**meta), [
            Rejection(
                STRUCTURE,
                f"{where}: keypoint_names is empty; the publisher must declare its keypoint "
                f"order (skeleton {skeleton.name!r}: {list(skeleton.keypoints)}); all {n} "
                "detections rejected",
                n,
            )
        ]
    # Checked on empty messages too: a publisher of another skeleton is told at once.
    try:
        order = _order(skeleton, names)
    except SkeletonError as exc:
        return Detections.empty(**meta), [
            Rejection(KEYPOINT_NAMES_MISMATCH, f"{where}: keypoint_names: {exc}; all rejected", n)
        ]
    if not n:
        return Detections.empty(**meta), []

    problems: list[Rejection] = []
    kept: list[Detection2D] = []
    for i, det in enumerate(msg.detections):
        if len(det.keypoints) != len(names):
            problems.append(
                Rejection(
                    STRUCTURE,
                    f"{where}: detections[{i}].keypoints has {len(det.keypoints)} entries but "
                    f"keypoint_names declares {len(names)}; detection rejected",
                )
            )
            continue
        kept.append(det)
    if not kept:
        return Detections.empty(**meta), problems
    boxes = np.array([(d.x1, d.y1, d.x2, d.y2) for d in kept], dtype=np.float64)
    scores = np.array([d.score for d in kept], dtype=np.float64)
    keypoints = np.array(
        [[(k.x, k.y, k.confidence) for k in d.keypoints] for d in kept], dtype=np.float64
    )
    if order is not None:
        keypoints = keypoints[:, order, :]
    track_ids = np.array([d.track_id for d in kept], dtype=np.int64)
    confirmed = np.array([d.track_confirmed for d in kept], dtype=bool)
    return Detections(boxes, scores, keypoints, track_ids, confirmed, **meta), problems


def in_skeleton_order(det: Detections, skeleton: Skeleton) -> tuple[Detections, Rejection | None]:
    """``det`` (handed over in this process, not as a message) in ``skeleton``'s keypoint order.

    Detections whose names are not the skeleton's are rejected, as
    :func:`detections_from_msg` rejects such a message.
    """
    if tuple(det.keypoint_names) == skeleton.keypoints:
        return det, None
    try:
        return det.reordered(skeleton), None
    except SkeletonError as exc:
        text = f"camera {det.camera!r} stamp {det.stamp_ns}: keypoint_names: {exc}; all rejected"
        # No detection kept: the empty arrays take the skeleton's shape.
        empty = replace(det.select(np.zeros(0, np.intp)), keypoint_names=skeleton.keypoints)
        return empty, Rejection(KEYPOINT_NAMES_MISMATCH, text, len(det))


def detections_to_msg(det: Detections, header: Header) -> Detection2DArray:
    """``det`` as a message with the given header (copied from the source image)."""
    msg = Detection2DArray()
    msg.header = header
    msg.camera_name = det.camera
    msg.image_width, msg.image_height = (int(v) for v in det.image_size)
    msg.keypoint_names = list(det.keypoint_names)
    kps = det.keypoints.astype(np.float32).tolist()
    boxes = det.boxes.astype(np.float32).tolist()
    scores = det.scores.astype(np.float32).tolist()
    msg.detections = [
        Detection2D(
            x1=box[0],
            y1=box[1],
            x2=box[2],
            y2=box[3],
            score=score,
            keypoints=[Keypoint2D(x=k[0], y=k[1], confidence=k[2]) for k in kp],
            track_id=int(tid),
            track_confirmed=bool(conf),
        )
        for box, score, kp, tid, conf in zip(
            boxes, scores, kps, det.track_ids.tolist(), det.confirmed.tolist(), strict=True
        )
    ]
    return msg
