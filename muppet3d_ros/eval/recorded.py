"""Fused 3D poses read back from a recorded bag (``/muppet3d/poses``), as arrays."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..bag.reader import BagReader
from ..core.keypoints import PIGEON, Skeleton
from ..messages import animal_poses_from_msgs

POSES_TOPIC = "/muppet3d/poses"


@dataclass
class RecordedPoses:
    """One ``AnimalPose3DArray`` as arrays (the fields :func:`tracks3d_from_outputs` reads)."""

    stamp_ns: int
    ids: np.ndarray  # (M,)
    keypoints: np.ndarray  # (M, K, 3) metres
    confidence: np.ndarray  # (M, K)
    num_views: np.ndarray  # (M, K)
    state: np.ndarray  # (M,)
    reproj_error: np.ndarray  # (M,)
    received_ns: int = 0  # when the recorder received it
    frame_sets_shed: int = 0  # shed upstream since the previous message


def read_recorded_poses(
    bag: Path, topic: str = POSES_TOPIC, skeleton: Skeleton = PIGEON
) -> list[RecordedPoses]:
    """Every pose message of ``topic`` in ``bag``, in header-stamp order.

    Keypoints are taken by the names each message carries into ``skeleton``'s
    order (``ValueError``, from :class:`~muppet3d_ros.core.keypoints.SkeletonError`,
    where they are not its keypoints).
    """
    K = skeleton.num_keypoints
    out: list[RecordedPoses] = []
    with BagReader(bag) as reader:
        if topic not in reader.topics:
            raise ValueError(f"bag {bag} has no {topic} topic (was the fusion node running?)")
        for message in reader.messages(topics=[topic]):
            msg = reader.decode(message)
            index = skeleton.reorder_index(list(msg.keypoint_names))
            poses = animal_poses_from_msgs(msg.animals, K, index)
            stamp = msg.header.stamp
            out.append(
                RecordedPoses(
                    stamp_ns=int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
                    ids=poses.ids,
                    keypoints=poses.keypoints,
                    confidence=poses.confidence,
                    num_views=poses.num_views,
                    state=poses.state,
                    reproj_error=poses.reproj_error,
                    received_ns=message.stamp_ns,
                    # Absent from poses recorded before the field existed.
                    frame_sets_shed=int(getattr(msg, "frame_sets_shed", 0)),
                )
            )
    out.sort(key=lambda p: p.stamp_ns)
    return out
