"""Head position and gaze direction of a bird from its 3D keypoints.

The head frame: x forward (nose -> beak), y to the bird's left (right eye ->
left eye, made orthogonal to x), z up (x cross y). A pigeon's eyes look
sideways, so "gaze" here is the head's forward axis, the direction a VR
stimulus is usually placed relative to.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .keypoints import BEAK, LEFT_EYE, NOSE, RIGHT_EYE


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


def head_pose(keypoints: np.ndarray) -> HeadPose | None:
    """The head pose from ``(K, 3)`` canonical keypoints, or None when the head is not seen.

    Needs the beak and the nose; the eyes, when both are present, fix the roll
    and join the head position (the mean of the head keypoints present).
    """
    with np.errstate(all="ignore"):  # non-finite input ends in None, not in a warning
        return _head_pose(np.asarray(keypoints, dtype=np.float64))


def _head_pose(kp: np.ndarray) -> HeadPose | None:
    forward = _unit(kp[BEAK] - kp[NOSE])
    if forward is None:
        return None
    head = kp[[BEAK, NOSE, LEFT_EYE, RIGHT_EYE]]
    position = np.nanmean(head[np.isfinite(head).all(axis=1)], axis=0)
    lateral = kp[LEFT_EYE] - kp[RIGHT_EYE]
    left = _unit(lateral - forward * float(lateral @ forward))
    if left is None:  # eyes missing: keep the head level (no roll)
        left = _unit(np.cross(np.array([0.0, 0.0, 1.0]), forward))
        if left is None:  # looking straight up or down
            left = np.array([0.0, 1.0, 0.0])
    up = np.cross(forward, left)
    R = np.column_stack([forward, left, up])
    return HeadPose(position, forward, R, rotation_to_quaternion(R))
