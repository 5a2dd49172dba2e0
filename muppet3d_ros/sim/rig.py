"""A synthetic camera rig around a pigeon arena, laid out like 3D-POP's.

The arena floor is the rectangle ``|x| <= ARENA_HALF[0]``, ``|y| <= ARENA_HALF[1]``
at ``z = 0`` (2 m x 1.5 m, world frame REP-103, metres, z up). Cameras stand on
a larger rectangle around it at about 1.45 m height and look inward and down at
the arena centre. Focal length 0.7 x image width (about 71 degrees horizontal
field of view, the same at any resolution, so a 640x360 rig is a scaled 4K rig),
with small OpenCV distortion ``(k1, k2, p1, p2, k3)``.

>>> rig = make_rig(n_cameras=4, width=640, height=360, seed=0)
>>> rig.names, rig[0].frame_id
(['cam0', 'cam1', 'cam2', 'cam3'], 'cam0_optical_frame')
"""

from __future__ import annotations

import numpy as np

from muppet3d_ros.core.camera import Camera, Rig
from muppet3d_ros.core.world import WorldFrame

#: Half extents (x, y) of the arena floor, metres.
ARENA_HALF = np.array([1.0, 0.75])
#: Half extents (x, y) of the rectangle the cameras stand on, metres.
CAMERA_HALF = np.array([1.6, 1.25])
CAMERA_HEIGHT = 1.45
LOOK_AT = np.array([0.0, 0.0, 0.1])
FOCAL_PER_WIDTH = 0.7
#: Nominal distortion (k1, k2, p1, p2, k3); each camera varies it by up to 25 %.
NOMINAL_DIST = np.array([-0.08, 0.03, 3e-4, -2e-4, -0.005])


def look_at_rotation(center: np.ndarray, target: np.ndarray) -> np.ndarray:
    """World-to-camera rotation of an optical frame at ``center`` looking at ``target``.

    Rows are the camera's x (right), y (down) and z (forward) axes in world
    coordinates; the image is level (camera x parallel to the floor).
    """
    forward = target - center
    forward = forward / np.linalg.norm(forward)
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    down = np.cross(forward, right)
    return np.stack([right, down, forward])


def _perimeter_points(n: int) -> np.ndarray:
    """``n`` points on the camera rectangle, evenly spaced by angle, the first at a corner."""
    angles = np.deg2rad(45.0) + 2 * np.pi * np.arange(n) / n
    d = np.stack([np.cos(angles), np.sin(angles)], axis=1)
    # Scale each direction to hit the rectangle's boundary.
    s = np.min(CAMERA_HALF / np.maximum(np.abs(d), 1e-12), axis=1)
    return d * s[:, None]


def make_rig(n_cameras: int = 4, width: int = 640, height: int = 360, seed: int = 0) -> Rig:
    """A rig of ``n_cameras`` cameras ``cam0..`` around the arena (deterministic from ``seed``).

    Each camera's position, aim, focal length and distortion are perturbed a
    little (a few cm, a few mm of aim, 2 % focal, 25 % distortion) so the
    cameras are not identical.
    """
    if n_cameras < 1:
        raise ValueError(f"make_rig: n_cameras={n_cameras}; a rig needs at least one camera")
    rng = np.random.default_rng(np.random.SeedSequence([seed, 0x516]))
    cams = []
    for k, xy in enumerate(_perimeter_points(n_cameras)):
        center = np.array([xy[0], xy[1], CAMERA_HEIGHT]) + rng.normal(0, 0.03, 3)
        target = LOOK_AT + np.append(rng.normal(0, 0.05, 2), 0.0)
        R = look_at_rotation(center, target)
        f = FOCAL_PER_WIDTH * width * (1 + rng.normal(0, 0.02))
        K = np.array(
            [
                [f, 0.0, width / 2 + rng.normal(0, 0.005 * width)],
                [0.0, f, height / 2 + rng.normal(0, 0.005 * width)],
                [0.0, 0.0, 1.0],
            ]
        )
        dist = NOMINAL_DIST * (1 + rng.uniform(-0.25, 0.25, 5))
        cams.append(Camera(f"cam{k}", width, height, K, dist, R, -R @ center))
    return Rig(cams, world=WorldFrame(np.array([0.0, 0.0, 1.0]), 0.0, "the simulator's loft"))
