"""Reading the project's messages into core objects, without ROS.

The functions read rclpy messages and rosbags typestore messages alike: both
carry the same field names, so the live nodes and the offline pipeline turn
the same ``muppet3d_ros/Detection2DArray`` into the same
:class:`~muppet3d_ros.core.detections.Detections`. Building a message needs a
message class; where one is built here, the caller passes the class
(rclpy's or a typestore's).

A message declares its keypoint order (``keypoint_names``); the detections come
out in the order of the receiving skeleton. Structural problems (a keypoint
count that disagrees with the declared order, an undeclared order, or names
that are not the skeleton's) are reported as :class:`Rejection`\\ s naming the
field; the detections that are fine are kept.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any

import numpy as np

from .core.detections import Detections
from .core.keypoints import PIGEON, Skeleton, SkeletonError

#: Rejection reasons, as the nodes count them (``rejected/<reason>``).
KEYPOINT_NAMES_MISMATCH = "keypoint_names"
STRUCTURE = "structure"


def stamp_to_ns(stamp: Any) -> int:
    """A ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def ns_to_stamp(ns: int, time_type: type) -> Any:
    """Integer nanoseconds as a ``builtin_interfaces/Time`` of class ``time_type``."""
    sec, nanosec = divmod(int(ns), 1_000_000_000)
    return time_type(sec=sec, nanosec=nanosec)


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
    msg: Any, skeleton: Skeleton = PIGEON
) -> tuple[Detections, list[Rejection]]:
    """A Detection2DArray's detections in ``skeleton``'s keypoint order, and what was rejected."""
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
    kept: list[Any] = []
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
