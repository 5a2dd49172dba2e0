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

from collections.abc import Sequence
from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, NamedTuple

import numpy as np

from .core.detections import Detections
from .core.head import HeadPose, head_poses
from .core.keypoints import PIGEON, Skeleton, SkeletonError
from .core.predict import expected_error_m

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


class PoseTypes(NamedTuple):
    """The message classes an ``AnimalPose3D`` is built of (rclpy's or a typestore's)."""

    animal: type
    point: type
    vector: type
    pose: type
    quaternion: type


@dataclass
class AnimalPoses:
    """M animals' fields as arrays, NaN where missing (what the messages carry as masks).

    ``velocity``, ``position_std`` and ``age_s`` are NaN throughout where the
    source has none (poses recorded before the fields existed, ground truth).
    """

    ids: np.ndarray  # (M,) int64
    state: np.ndarray  # (M,) uint8
    keypoints: np.ndarray  # (M, K, 3) metres
    confidence: np.ndarray  # (M, K)
    num_views: np.ndarray  # (M, K) int64
    reproj_error: np.ndarray  # (M,) px
    velocity: np.ndarray  # (M, K, 3) m/s
    position_std: np.ndarray  # (M, K) metres per axis
    age_s: np.ndarray  # (M,) seconds since last triangulated


def _quantity(values: Any, shape: tuple[int, ...]) -> np.ndarray:
    return np.asarray(values, dtype=np.float64).reshape(shape)


def animal_pose_msgs(
    poses: AnimalPoses,
    types: PoseTypes,
    skeleton: Skeleton | None = None,
    up: np.ndarray | None = None,
) -> list[Any]:
    """``AnimalPose3D`` messages of ``poses`` (in ``skeleton``'s keypoint order).

    No float field carries NaN: a missing keypoint, velocity or std is 0 with
    ``valid`` false, a missing reprojection error 0 with ``has_reprojection_error``
    false. The head pose is given where ``skeleton`` declares a head and sees it
    (``up``: the world's up axis, z where None).
    """
    m = len(poses.ids)
    kp = np.asarray(poses.keypoints, dtype=np.float64)
    k = kp.shape[1] if kp.ndim == 3 else 0
    kp = kp.reshape(m, k, 3)
    vel = _quantity(poses.velocity, (m, k, 3))
    std = _quantity(poses.position_std, (m, k))
    valid = np.isfinite(kp).all(axis=2)
    vel = np.where(valid[..., None] & np.isfinite(vel), vel, 0.0)
    std = np.where(valid & np.isfinite(std), std, 0.0)
    expected = np.nan_to_num(expected_error_m(np.where(valid, std, np.nan)), nan=0.0)
    kp = np.where(valid[..., None], kp, np.nan)
    kp0 = np.where(valid[..., None], kp, 0.0)
    conf = np.clip(np.nan_to_num(_quantity(poses.confidence, (m, k)), nan=0.0), 0.0, 1.0)
    views = np.clip(np.asarray(poses.num_views).reshape(m, k), 0, np.iinfo(np.uint16).max)
    reproj = _quantity(poses.reproj_error, (m,))
    age = np.nan_to_num(_quantity(poses.age_s, (m,)), nan=0.0)
    if skeleton is not None and skeleton.head is not None:
        heads = head_poses(kp, skeleton, up)
    else:
        heads = [None] * m
    out = []
    for a, pose in enumerate(heads):
        out.append(
            types.animal(
                id=int(poses.ids[a]),
                state=int(poses.state[a]),
                keypoints=[types.point(x=x, y=y, z=z) for x, y, z in kp0[a].tolist()],
                confidence=conf[a].astype(np.float32),
                num_views=views[a].astype(np.uint16),
                reprojection_error=float(reproj[a]) if np.isfinite(reproj[a]) else 0.0,
                has_reprojection_error=bool(np.isfinite(reproj[a])),
                valid=valid[a].copy(),
                velocities=[types.vector(x=x, y=y, z=z) for x, y, z in vel[a].tolist()],
                position_std=std[a].astype(np.float32),
                age_s=float(age[a]),
                expected_error_m=float(expected[a]),
                head=_pose_msg(types, pose),
                has_head=pose is not None,
            )
        )
    return out


def _pose_msg(types: PoseTypes, head: HeadPose | None) -> Any:
    if head is None:
        position, quaternion = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    else:
        position, quaternion = head.position.tolist(), head.quaternion.tolist()
    x, y, z = position
    qx, qy, qz, qw = quaternion
    return types.pose(
        position=types.point(x=x, y=y, z=z),
        orientation=types.quaternion(x=qx, y=qy, z=qz, w=qw),
    )


def animal_poses_from_msgs(
    animals: Sequence[Any], num_keypoints: int, order: np.ndarray | None = None
) -> AnimalPoses:
    """``AnimalPose3D`` messages (any recorded version) as :class:`AnimalPoses`.

    ``order`` takes the messages' keypoints into the receiver's order
    (:meth:`Skeleton.reorder_index`); None keeps theirs. Messages recorded
    before the masks existed mark missing values with NaN; both read the same.
    """
    m, k = len(animals), num_keypoints

    def per_keypoint(name: str, dtype: type, fill: float) -> np.ndarray:
        rows = [getattr(a, name, None) for a in animals]
        if not rows or any(r is None or len(r) != k for r in rows):
            return np.full((m, k), fill, dtype=dtype)
        return np.array([np.asarray(r, dtype=dtype) for r in rows], dtype=dtype).reshape(m, k)

    def points(name: str) -> np.ndarray:
        rows = [getattr(a, name, None) for a in animals]
        if not rows or any(r is None or len(r) != k for r in rows):
            return np.full((m, k, 3), np.nan)
        return np.array([[(p.x, p.y, p.z) for p in r] for r in rows], dtype=np.float64).reshape(
            m, k, 3
        )

    kp = points("keypoints")
    legacy = not all(hasattr(a, "valid") for a in animals)
    valid = np.isfinite(kp).all(axis=2) if legacy else per_keypoint("valid", bool, False)
    vel, std = points("velocities"), per_keypoint("position_std", np.float64, np.nan)
    kp, vel = (np.where(valid[..., None], q, np.nan) for q in (kp, vel))
    std = np.where(valid, std, np.nan)
    reproj = np.array([float(a.reprojection_error) for a in animals], dtype=np.float64)
    if not legacy:
        has = np.array([bool(a.has_reprojection_error) for a in animals], dtype=bool)
        reproj = np.where(has, reproj, np.nan)
    age = np.array([float(getattr(a, "age_s", np.nan)) for a in animals], dtype=np.float64)
    poses = AnimalPoses(
        ids=np.array([a.id for a in animals], dtype=np.int64),
        state=np.array([a.state for a in animals], dtype=np.uint8),
        keypoints=kp,
        confidence=per_keypoint("confidence", np.float64, 0.0),
        num_views=per_keypoint("num_views", np.int64, 0),
        reproj_error=reproj,
        velocity=vel,
        position_std=std,
        age_s=age,
    )
    if order is not None:
        for name in ("keypoints", "confidence", "num_views", "velocity", "position_std"):
            setattr(poses, name, getattr(poses, name)[:, order])
    return poses
