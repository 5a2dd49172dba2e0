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

from .keypoints import PIGEON, Skeleton, SkeletonError


@dataclass
class HeadPose:
    """Head position (metres, world frame) and orientation."""

    position: np.ndarray  # (3,)
    forward: np.ndarray  # (3,) unit vector nose -> beak
    rotation: np.ndarray  # (3, 3) columns: forward, left, up
    quaternion: np.ndarray  # (4,) x, y, z, w


def _unit(v: np.ndarray) -> np.ndarray | None:
    n = float(np.linalg.norm(v))
    return v / n if np.isfinite(n) and n > 1e-9 else None


def rotation_to_quaternion(R: np.ndarray) -> np.ndarray:
    """Rotation matrix to unit quaternion ``(x, y, z, w)`` (Shepperd's method)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * np.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    else:
        i = int(np.argmax(np.diag(R)))
        j, k = (i + 1) % 3, (i + 2) % 3
        s = 2.0 * np.sqrt(1.0 + R[i, i] - R[j, j] - R[k, k])
        q = [0.0, 0.0, 0.0, (R[k, j] - R[j, k]) / s]
        q[i] = s / 4
        q[j] = (R[j, i] + R[i, j]) / s
        q[k] = (R[k, i] + R[i, k]) / s
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q)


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
    if skeleton.head is None:
        raise SkeletonError(
            f"skeleton {skeleton.name!r} declares no head (its file's 'head:' entry); "
            "a head pose needs at least its front and back keypoints"
        )
    with np.errstate(all="ignore"):  # non-finite input ends in None, not in a warning
        up = _Z_UP if up is None else np.asarray(up, dtype=np.float64)
        return _head_pose(np.asarray(keypoints, dtype=np.float64), skeleton, up)


_Z_UP = np.array([0.0, 0.0, 1.0])


def _head_pose(kp: np.ndarray, skeleton: Skeleton, up: np.ndarray) -> HeadPose | None:
    h = skeleton.head
    assert h is not None
    forward = _unit(kp[h.front] - kp[list(h.back)].mean(axis=0))
    if forward is None:
        return None
    head = kp[list(h.indices)]
    position = np.nanmean(head[np.isfinite(head).all(axis=1)], axis=0)
    no_pair = h.left is None or h.right is None
    lateral = np.full(3, np.nan) if no_pair else kp[h.left] - kp[h.right]
    left = _unit(lateral - forward * float(lateral @ forward))
    if left is None:  # eyes missing: keep the head level (no roll)
        left = _unit(np.cross(up, forward))
        if left is None:  # looking straight up or down
            left = np.array([0.0, 1.0, 0.0])
    up = np.cross(forward, left)
    R = np.column_stack([forward, left, up])
    return HeadPose(position, forward, R, rotation_to_quaternion(R))
