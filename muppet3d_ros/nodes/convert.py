"""Building ``muppet3d_ros/Detection2DArray`` messages of rclpy from :class:`Detections`.

Reading them back is ROS-free and lives in :mod:`muppet3d_ros.messages`.
"""

from __future__ import annotations

import numpy as np
from std_msgs.msg import Header

from muppet3d_ros.msg import Detection2D, Detection2DArray, Keypoint2D

from ..core.detections import Detections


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
