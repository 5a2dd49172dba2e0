"""Which of a recording's topics a replay into the live graph plays."""

from __future__ import annotations

import re
from collections.abc import Mapping, Sequence
from pathlib import Path

from .reader import BagReader

IMAGE_TYPES = frozenset({"sensor_msgs/msg/Image", "sensor_msgs/msg/CompressedImage"})
# What cameras and the rig give: the graph makes everything else itself.
SOURCE_TYPES = IMAGE_TYPES | frozenset(
    {
        "sensor_msgs/msg/CameraInfo",
        "muppet3d_ros/msg/RigCalibration",
        "tf2_msgs/msg/TFMessage",
    }
)
CAMERA_TYPES = IMAGE_TYPES | {"sensor_msgs/msg/CameraInfo"}
# A pose node's output, /<cam>/detections (not ground truth under another name).
DETECTIONS_TOPIC = re.compile(r"^/[^/]+/detections$")


def replay_topics(
    topics: Mapping[str, str],
    detections: bool = False,
    cameras: Sequence[str] | None = None,
    compressed: bool | None = None,
) -> tuple[list[str], list[str]]:
    """``(played, left out)`` of a bag's ``topic -> message type``.

    Played: images, camera_info, the calibration and tf. Recorded detections,
    tracks and fused outputs are left out, since the graph publishes its own on
    the same topics (a replayed ``/cam0/detections`` beside the pose node's would
    reach the tracker twice per frame); ``detections`` plays the recorded
    ``/<cam>/detections`` instead of the images (no pose nodes run then).
    ``cameras`` keeps only those cameras' topics (the graph serves those);
    ``compressed`` keeps one image transport where a bag has both, so the pose
    node does not get every frame twice.
    """
    if detections:
        played = [
            t
            for t, msgtype in topics.items()
            if DETECTIONS_TOPIC.match(t) or (msgtype in SOURCE_TYPES - IMAGE_TYPES)
        ]
    else:
        played = [t for t, msgtype in topics.items() if msgtype in SOURCE_TYPES]
    if compressed is not None:
        other = "sensor_msgs/msg/Image" if compressed else "sensor_msgs/msg/CompressedImage"
        played = [t for t in played if topics[t] != other]
    if cameras is not None:
        played = [t for t in played if not _per_camera(t, topics[t]) or _camera(t) in cameras]
    return sorted(played), sorted(set(topics) - set(played))


def bag_replay_topics(
    bag: str | Path,
    detections: bool = False,
    cameras: Sequence[str] | None = None,
    compressed: bool | None = None,
) -> list[str]:
    """The topics of the bag at ``bag`` that a replay plays (see :func:`replay_topics`)."""
    with BagReader(bag) as reader:
        topics = {t: info.msgtype for t, info in reader.topics.items()}
    return replay_topics(topics, detections, cameras, compressed)[0]


def _camera(topic: str) -> str:
    return topic.split("/")[1]


def _per_camera(topic: str, msgtype: str) -> bool:
    # Calibration and tf serve the whole rig; the rest lives under /<cam>/.
    return msgtype in CAMERA_TYPES or bool(DETECTIONS_TOPIC.match(topic))
