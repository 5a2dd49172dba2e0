"""Which of a recording's topics a replay into the live graph plays."""

from __future__ import annotations

import re
from collections.abc import Mapping

IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"})
# What cameras and the rig give: the graph makes everything else itself.
SOURCE_TYPES = IMAGE_TYPES | frozenset(
    {
        "sensor_msgs/msg/CameraInfo",
        "muppet3d_ros/msg/RigCalibration",
        "tf2_msgs/msg/TFMessage",
    }
)
# A pose node's output, /<cam>/detections (not ground truth under another name).
DETECTIONS_TOPIC = re.compile(r"^/[^/]+/detections$")


def replay_topics(
    topics: Mapping[str, str], detections: bool = False
) -> tuple[list[str], list[str]]:
    """``(played, left out)`` of a bag's ``topic -> message type``.

    Played: images, camera_info, the calibration and tf. Recorded detections,
    tracks and fused outputs are left out, since the graph publishes its own on
    the same topics (a replayed ``/cam0/detections`` beside the pose node's would
    reach the tracker twice per frame); ``detections`` plays the recorded
    ``/<cam>/detections`` instead of the images (no pose nodes run then).
    """
    if detections:
        played = [
            t
            for t, msgtype in topics.items()
            if DETECTIONS_TOPIC.match(t) or (msgtype in SOURCE_TYPES - IMAGE_TYPES)
        ]
    else:
        played = [t for t, msgtype in topics.items() if msgtype in SOURCE_TYPES]
    return sorted(played), sorted(set(topics) - set(played))
