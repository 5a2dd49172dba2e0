"""Keypoint visibility by casting rays against the birds' ellipsoids.

A keypoint is *occluded* in a camera when the segment from the camera centre to
the keypoint enters any ellipsoid of a present bird (another bird's, or its
own body's for self-occlusion) more than :data:`OCCLUSION_TOLERANCE` before
reaching it, or when the keypoint lies inside one. Keypoints are points on the
ellipsoid surfaces (:mod:`.body`) and :mod:`.render` draws the same ellipsoids
with a z-buffer, so "visible" means "drawn at that pixel".
"""

from __future__ import annotations

import numpy as np

from muppet3d_ros.core.camera import Camera
from muppet3d_ros.sim.body import BirdParts

#: A surface must lie this far (metres) in front of a keypoint to hide it.
OCCLUSION_TOLERANCE = 0.004

OUTSIDE, OCCLUDED, VISIBLE = 0, 1, 2


def occluded(
    origin: np.ndarray, points: np.ndarray, parts: BirdParts, part_active: np.ndarray
) -> np.ndarray:
    """Whether each point is hidden from ``origin`` by an ellipsoid.

    Args:
        origin: ``(3,)`` camera centre.
        points: ``(F, K, 3)`` points (NaN allowed: never occluded).
        parts: ellipsoids with leading shape ``(F, E)`` (birds x parts flattened).
        part_active: ``(F, E)`` which ellipsoids exist.

    Returns:
        ``(F, K)`` bool.
    """
    inv_a = 1.0 / parts.axes  # (F, E, 3)
    R_t = np.swapaxes(parts.rotations, -1, -2)  # world -> part
    m = np.einsum("feij,fej->fei", R_t, origin - parts.centers) * inv_a  # (F, E, 3)
    ray = points - origin  # (F, K, 3)
    length = np.linalg.norm(ray, axis=-1)  # (F, K)
    v = np.einsum("feij,fkj->fkei", R_t, ray) * inv_a[:, None]  # (F, K, E, 3)
    a = np.einsum("fkei,fkei->fke", v, v)
    b = np.einsum("fkei,fei->fke", v, m)
    c = np.einsum("fei,fei->fe", m, m)[:, None, :] - 1.0
    disc = b * b - a * c
    root = np.sqrt(np.maximum(disc, 0.0))
    s_in = (-b - root) / a
    s_out = (-b + root) / a
    limit = 1.0 - OCCLUSION_TOLERANCE / length
    hit = (disc > 0) & (s_out > 0) & (s_in < limit[..., None]) & part_active[:, None, :]
    with np.errstate(invalid="ignore"):
        return np.any(hit, axis=-1) & np.isfinite(length)


def visibility(
    camera: Camera,
    keypoints3d: np.ndarray,
    keypoints2d: np.ndarray,
    parts: BirdParts,
    present: np.ndarray,
    chunk: int = 32,
) -> np.ndarray:
    """Visibility flags of every keypoint in one camera.

    Args:
        camera: the camera.
        keypoints3d: ``(T, A, 9, 3)`` world keypoints (NaN where absent).
        keypoints2d: ``(T, A, 9, 2)`` their projections in ``camera``.
        parts: ellipsoids with leading shape ``(T, A)``.
        present: ``(T, A)`` bool.

    Returns:
        ``(T, A, 9)`` uint8: 0 outside the image, behind the camera or absent;
        1 occluded; 2 visible.
    """
    T, A, K, _ = keypoints3d.shape
    P = parts.centers.shape[2]
    inside = camera.in_image(keypoints2d) & present[..., None]
    hidden = np.zeros((T, A * K), dtype=bool)
    origin = camera.center
    for t0 in range(0, T, chunk):
        sl = slice(t0, min(T, t0 + chunk))
        n = sl.stop - sl.start
        flat = BirdParts(
            parts.centers[sl].reshape(n, A * P, 3),
            parts.rotations[sl].reshape(n, A * P, 3, 3),
            parts.axes[sl].reshape(n, A * P, 3),
        )
        active = np.repeat(present[sl], P, axis=1)
        hidden[sl] = occluded(origin, keypoints3d[sl].reshape(n, A * K, 3), flat, active)
    hidden = hidden.reshape(T, A, K)
    return np.where(inside, np.where(hidden, OCCLUDED, VISIBLE), OUTSIDE).astype(np.uint8)
