"""A rigid 9-keypoint bird and three placements of it, shared by the identity tests."""

from __future__ import annotations

import numpy as np

from muppet3d_ros.sim.rig import make_rig

RIG = make_rig(4, 640, 360, seed=3)
# About 0.25 m long: offsets of the keypoints (canonical order) from its centre (m).
SHAPE = np.array(
    [
        [0.14, 0.0, 0.16],
        [0.11, 0.0, 0.17],
        [0.10, 0.02, 0.18],
        [0.10, -0.02, 0.18],
        [0.00, 0.05, 0.10],
        [0.00, -0.05, 0.10],
        [0.03, 0.0, 0.13],
        [-0.01, 0.0, 0.04],
        [-0.12, 0.0, 0.07],
    ]
)
CENTRES = np.array([[-0.5, -0.3, 0.0], [0.4, 0.2, 0.0], [0.0, 0.45, 0.0]])
