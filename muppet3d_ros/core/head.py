"""Head position and gaze direction of an animal from its 3D keypoints.

The skeleton's ``head`` names the keypoints (:class:`~muppet3d_ros.core.keypoints.HeadKeypoints`).
The head frame: x forward (back -> front: a pigeon's nose -> beak), y to the
animal's left (right -> left keypoint, made orthogonal to x), z up (x cross
y). A pigeon's eyes look sideways, so "gaze" here is the head's forward axis,
the direction a VR stimulus is usually placed relative to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.spatial.transform import Rotation

from .keypoints import PIGEON, Skeleton, SkeletonError


@dataclass
class HeadPose:
    """Head position (metres, world frame) and orientation."""

    position: np.ndarray  # (3,)
    forward: np.ndarray  # (3,) unit vector nose -> beak
    rotation: np.ndarray  # (3, 3) columns: forward, left, up
    quaternion: np.ndarray  # (4,) x, y, z, w


def _units(v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``v`` scaled to unit length, and which rows could be (finite, not zero)."""
    n = np.linalg.norm(v, axis=-1)
    ok = np.isfinite(n) & (n > 1e-9)
    return v / np.where(ok, n, 1.0)[..., None], ok


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrices ``(..., 3, 3)`` to unit quaternions ``(..., 4)``, ``(x, y, z, w)``."""
    R = np.asarray(R, dtype=np.float64)
    quat = Rotation.from_matrix(R.reshape(-1, 3, 3)).as_quat()
    return quat.reshape((*R.shape[:-2], 4))


def head_pose(
    keypoints: np.ndarray, skeleton: Skeleton = PIGEON, up: np.ndarray | None = None
) -> HeadPose | None:
    """The head pose from ``(K, 3)`` keypoints in ``skeleton``'s order, or None when not seen.

    Needs the head's front and back; the left and right keypoints, when both
    are present, fix the roll (without them the head is kept level about
    ``up``, the world's up axis: REP-103's z by default); the head position is
    the mean of the head keypoints present. Raises
    :class:`~muppet3d_ros.core.keypoints.SkeletonError` when the skeleton declares no head.
    """
    return head_poses(np.asarray(keypoints, dtype=np.float64)[None], skeleton, up)[0]


def head_poses(
    keypoints: np.ndarray, skeleton: Skeleton = PIGEON, up: np.ndarray | None = None
) -> list[HeadPose | None]:
    """:func:`head_pose` of every animal of ``(M, K, 3)`` keypoints, in one pass."""
    h = skeleton.head
    if h is None:
        raise SkeletonError(
            f"skeleton {skeleton.name!r} declares no head (its file's 'head:' entry); "
            "a head pose needs at least its front and back keypoints"
        )
    kp = np.asarray(keypoints, dtype=np.float64)
    up = _Z_UP if up is None else np.asarray(up, dtype=np.float64)
    with np.errstate(all="ignore"):  # non-finite input ends in None, not in a warning
        forward, seen = _units(kp[:, h.front] - kp[:, list(h.back)].mean(axis=1))
        head = kp[:, list(h.indices)]
        present = np.isfinite(head).all(axis=2)
        position = (
            np.where(present[..., None], head, 0.0).sum(axis=1)
            / np.maximum(present.sum(axis=1), 1)[:, None]
        )
        if h.left is None or h.right is None:
            lateral = np.full_like(forward, np.nan)
        else:
            lateral = kp[:, h.left] - kp[:, h.right]
        left, rolled = _units(lateral - forward * (lateral * forward).sum(axis=1, keepdims=True))
        # Eyes missing: keep the head level (no roll); looking straight up or down: +y.
        level, leveled = _units(np.cross(up, forward))
        left = np.where(rolled[:, None], left, np.where(leveled[:, None], level, _Y))
        R = np.stack([forward, left, np.cross(forward, left)], axis=2)
    quats = rotation_to_quaternion(np.where(seen[:, None, None], R, np.eye(3)))
    return [
        HeadPose(position[a], forward[a], R[a], quats[a]) if seen[a] else None
        for a in range(len(kp))
    ]


_Z_UP = np.array([0.0, 0.0, 1.0])
_Y = np.array([0.0, 1.0, 0.0])
