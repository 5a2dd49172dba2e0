"""Conversion between ``muppet3d_ros/Detection2DArray`` and :class:`Detections`.

Structural problems of a message (a keypoint count that disagrees with the
declared order, an undeclared or unknown order) are reported per detection as
strings naming the field; the detections that are fine are kept.
"""

from __future__ import annotations

import numpy as np
from std_msgs.msg import Header

from muppet3d_ros.msg import Detection2D, Detection2DArray, Keypoint2D

from ..core.detections import Detections
from ..core.keypoints import KEYPOINT_NAMES, NUM_KEYPOINTS, reorder_index
from .common import stamp_to_ns


def detections_from_msg(msg: Detection2DArray) -> tuple[Detections, list[str]]:
    """The detections of ``msg`` in canonical keypoint order, and what was rejected and why."""
    meta = {
        "stamp_ns": stamp_to_ns(msg.header.stamp),
        "camera": msg.camera_name,
        "frame_id": msg.header.frame_id,
        "image_size": (int(msg.image_width), int(msg.image_height)),
    }
    where = f"camera {msg.camera_name!r} stamp {meta['stamp_ns']}"
    if not msg.detections:
        return Detections.empty(**meta), []
    names = list(msg.keypoint_names)
    if not names:
        return Detections.empty(**meta), [
            f"{where}: keypoint_names is empty; the publisher must declare its keypoint order "
            f"(canonical: {list(KEYPOINT_NAMES)}); all {len(msg.detections)} detections rejected"
        ]
    try:
        order = reorder_index(names)
    except ValueError as exc:
        return Detections.empty(**meta), [f"{where}: keypoint_names: {exc}; all rejected"]

    problems: list[str] = []
    kept: list[Detection2D] = []
    for i, det in enumerate(msg.detections):
        if len(det.keypoints) != NUM_KEYPOINTS:
            problems.append(
                f"{where}: detections[{i}].keypoints has {len(det.keypoints)} entries but "
                f"keypoint_names declares {NUM_KEYPOINTS}; detection rejected"
            )
            continue
        kept.append(det)
    if not kept:
        return Detections.empty(**meta), problems
    boxes = np.array([(d.x1, d.y1, d.x2, d.y2) for d in kept], dtype=np.float64)
    scores = np.array([d.score for d in kept], dtype=np.float64)
    keypoints = np.array(
        [[(k.x, k.y, k.confidence) for k in d.keypoints] for d in kept], dtype=np.float64
    )[:, order, :]
    track_ids = np.array([d.track_id for d in kept], dtype=np.int64)
    confirmed = np.array([d.track_confirmed for d in kept], dtype=bool)
    return Detections(boxes, scores, keypoints, track_ids, confirmed, **meta), problems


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
