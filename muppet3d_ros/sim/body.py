"""The simulated pigeon's body: a few ellipsoids, with the 9 keypoints on their surfaces.

A bird is built from :data:`PARTS` (body, tail, neck, head, beak, two legs),
each an ellipsoid with a centre, an orientation and three semi-axes. The same
ellipsoids are used for everything: the keypoints are points on their surfaces
(so a keypoint is exactly where it is drawn), :mod:`.visibility` casts rays
against them, and :mod:`.render` shades them with a z-buffer. Hence the
visibility flags agree with the rendered pixels.

Body frame: origin on the floor under the body, x forward, y left, z up
(metres). A bird of scale 1 is about 0.31 m from beak tip to tail tip and
0.25 m tall. Keypoints follow the canonical order of
:mod:`muppet3d_ros.core.keypoints`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from muppet3d_ros.core.keypoints import NUM_KEYPOINTS

PARTS: tuple[str, ...] = ("body", "tail", "neck", "head", "beak", "leg_left", "leg_right")
PART = {name: i for i, name in enumerate(PARTS)}
NUM_PARTS = len(PARTS)

#: Semi-axes (x, y, z) of every part of a scale-1 bird, in the part's own frame.
PART_AXES = np.array(
    [
        [0.105, 0.065, 0.070],  # body
        [0.062, 0.036, 0.012],  # tail
        [0.030, 0.028, 0.050],  # neck (z along the neck; length is set per frame)
        [0.028, 0.022, 0.025],  # head
        [0.018, 0.0055, 0.005],  # beak
        [0.009, 0.009, 0.032],  # left leg
        [0.009, 0.009, 0.032],  # right leg
    ]
)

BODY_CENTER = np.array([0.0, 0.0, 0.12])
BODY_PITCH = np.deg2rad(20.0)  # breast up
TAIL_CENTER = np.array([-0.12, 0.0, 0.10])
TAIL_PITCH = np.deg2rad(10.0)  # tail tip down
NECK_BASE = np.array([0.055, 0.0, 0.15])
BEAK_OFFSET = np.array([0.034, 0.0, -0.006])  # beak centre in the head frame
BEAK_PITCH = np.deg2rad(-10.0)
LEG_CENTERS = np.array([[0.0, 0.025, 0.032], [0.0, -0.025, 0.032]])
#: Resting head centre in the body frame.
HEAD_REST = np.array([0.085, 0.0, 0.225])

# Keypoint -> (part, direction in the part's unit-sphere coordinates). The
# surface point is centre + R @ (axes * dir / |dir|).
_KEYPOINT_SURFACE: tuple[tuple[str, tuple[float, float, float]], ...] = (
    ("beak", (1.0, 0.0, 0.0)),  # hd_beak: beak tip
    ("head", (0.75, 0.0, 0.66)),  # hd_nose: cere at the beak base
    ("head", (0.35, 0.92, 0.18)),  # hd_leftEye
    ("head", (0.35, -0.92, 0.18)),  # hd_rightEye
    ("body", (0.30, 0.80, 0.52)),  # bp_leftShoulder
    ("body", (0.30, -0.80, 0.52)),  # bp_rightShoulder
    ("body", (0.98, 0.0, -0.10)),  # bp_topKeel: upper breast
    ("body", (0.50, 0.0, -0.87)),  # bp_bottomKeel: lower breast, between the legs
    ("tail", (-1.0, 0.0, 0.0)),  # bp_tail: tail tip
)
KEYPOINT_PART = np.array([PART[p] for p, _ in _KEYPOINT_SURFACE], dtype=np.intp)
KEYPOINT_DIR = np.array([d for _, d in _KEYPOINT_SURFACE], dtype=np.float64)
KEYPOINT_DIR /= np.linalg.norm(KEYPOINT_DIR, axis=1, keepdims=True)
assert len(KEYPOINT_PART) == NUM_KEYPOINTS

#: Footprint discs (offset along the heading, radius) that bound the body and
#: tail on the floor; a last disc centred on the head bounds head and beak.
#: Two birds do not interpenetrate while no discs of theirs overlap.
BODY_DISCS = np.array([[-0.13, 0.05], [-0.035, 0.07], [0.045, 0.07]])
HEAD_DISC_RADIUS = 0.058


@dataclass
class BirdParts:
    """Ellipsoids of many birds: arrays with leading shape ``S`` (e.g. ``(T, A)``).

    Attributes:
        centers: ``S + (P, 3)`` world centres, metres.
        rotations: ``S + (P, 3, 3)`` part-to-world rotations (columns = part axes).
        axes: ``S + (P, 3)`` semi-axes, metres.
    """

    centers: np.ndarray
    rotations: np.ndarray
    axes: np.ndarray


def rot_z(angle: np.ndarray) -> np.ndarray:
    """Rotations about z, ``(..., 3, 3)``."""
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2
    )


def rot_pitch(angle: np.ndarray) -> np.ndarray:
    """Rotations about y that raise the x axis by ``angle`` (nose up), ``(..., 3, 3)``."""
    c, s = np.cos(angle), np.sin(angle)
    z, o = np.zeros_like(c), np.ones_like(c)
    return np.stack(
        [np.stack([c, z, -s], -1), np.stack([z, o, z], -1), np.stack([s, z, c], -1)], -2
    )


def build_parts(
    position: np.ndarray,
    heading: np.ndarray,
    head_center: np.ndarray,
    head_yaw: np.ndarray,
    head_pitch: np.ndarray,
    scale: np.ndarray,
) -> BirdParts:
    """Ellipsoids of birds in a given posture.

    Args:
        position: ``S + (2,)`` floor position (x, y) of the body origin, metres.
        heading: ``S`` yaw of the body, radians (0 = +x).
        head_center: ``S + (3,)`` head centre in the body frame (scale 1).
        head_yaw, head_pitch: ``S`` head orientation relative to the body, radians.
        scale: ``S`` size factor of each bird.
    """
    shape = heading.shape
    s = scale[..., None]
    R_body = rot_z(heading)  # S + (3, 3)
    origin = np.concatenate([position, np.zeros((*shape, 1))], axis=-1)

    def to_world(p_body: np.ndarray) -> np.ndarray:
        return origin + np.einsum("...ij,...j->...i", R_body, p_body * s)

    R_head_local = rot_z(head_yaw) @ rot_pitch(head_pitch)
    R_beak_local = R_head_local @ rot_pitch(np.full(shape, BEAK_PITCH))
    head_c = np.broadcast_to(head_center, (*shape, 3))
    beak_c = head_c + np.einsum("...ij,j->...i", R_head_local, BEAK_OFFSET)

    # The neck runs from a fixed base on the body to just below the head centre.
    neck_top = head_c - np.array([0.01, 0.0, 0.012])
    neck_vec = neck_top - NECK_BASE
    neck_len = np.linalg.norm(neck_vec, axis=-1)
    nz = neck_vec / neck_len[..., None]
    ny = np.array([0.0, 1.0, 0.0]) - nz[..., 1:2] * nz
    ny /= np.linalg.norm(ny, axis=-1, keepdims=True)
    nx = np.cross(ny, nz)
    R_neck_local = np.stack([nx, ny, nz], axis=-1)

    def const_rot(angle: float) -> np.ndarray:
        return np.broadcast_to(rot_pitch(np.array(angle)), (*shape, 3, 3))

    eye = np.broadcast_to(np.eye(3), (*shape, 3, 3))
    local_rots = [
        const_rot(BODY_PITCH),
        const_rot(TAIL_PITCH),
        R_neck_local,
        R_head_local,
        R_beak_local,
        eye,
        eye,
    ]
    local_centers = [
        np.broadcast_to(BODY_CENTER, (*shape, 3)),
        np.broadcast_to(TAIL_CENTER, (*shape, 3)),
        (NECK_BASE + neck_top) / 2,
        head_c,
        beak_c,
        np.broadcast_to(LEG_CENTERS[0], (*shape, 3)),
        np.broadcast_to(LEG_CENTERS[1], (*shape, 3)),
    ]
    centers = np.stack([to_world(c) for c in local_centers], axis=-2)
    rotations = np.stack([R_body @ r for r in local_rots], axis=-3)
    axes = np.broadcast_to(PART_AXES, shape + PART_AXES.shape).copy()
    axes[..., PART["neck"], 2] = neck_len / 2 + 0.012
    axes *= s[..., None]
    return BirdParts(centers, rotations, axes)


def surface_point(parts: BirdParts, part: np.ndarray, direction: np.ndarray) -> np.ndarray:
    """Surface points ``S + (N, 3)`` of parts ``(N,)`` along unit directions ``(N, 3)``."""
    c = parts.centers[..., part, :]
    R = parts.rotations[..., part, :, :]
    a = parts.axes[..., part, :]
    return c + np.einsum("...ij,...j->...i", R, a * direction)


def keypoints(parts: BirdParts) -> np.ndarray:
    """The 9 canonical keypoints of every bird, ``S + (9, 3)`` world metres."""
    return surface_point(parts, KEYPOINT_PART, KEYPOINT_DIR)


def footprint_discs(
    position: np.ndarray, heading: np.ndarray, head_xy_world: np.ndarray, scale: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Floor discs bounding each bird: centres ``S + (D, 2)`` and radii ``S + (D,)``."""
    fwd = np.stack([np.cos(heading), np.sin(heading)], axis=-1)
    s = scale[..., None]
    body = position[..., None, :] + (BODY_DISCS[:, 0] * s)[..., None] * fwd[..., None, :]
    centers = np.concatenate([body, head_xy_world[..., None, :]], axis=-2)
    radii = np.concatenate([BODY_DISCS[:, 1] * s, HEAD_DISC_RADIUS * s], axis=-1)
    return centers, radii
