"""Synthetic birds for the pose tests: ellipse bodies with coloured keypoint dots, known truth."""

from __future__ import annotations

import cv2
import numpy as np

from muppet3d_ros.core.keypoints import NUM_KEYPOINTS

# Keypoint layout of a bird facing +x, in units of its size (canonical order).
LAYOUT = np.array(
    [
        [0.50, 0.00],  # beak
        [0.36, 0.00],  # nose
        [0.30, -0.08],  # left eye
        [0.30, 0.08],  # right eye
        [0.02, -0.18],  # left shoulder
        [0.02, 0.18],  # right shoulder
        [0.10, 0.00],  # top keel
        [-0.10, 0.00],  # bottom keel
        [-0.45, 0.00],  # tail
    ]
)
COLOURS = np.array(
    [
        [255, 255, 255],
        [0, 255, 255],
        [255, 0, 0],
        [0, 0, 255],
        [255, 0, 255],
        [0, 255, 0],
        [255, 255, 0],
        [128, 128, 255],
        [0, 128, 255],
    ],
    np.uint8,
)


def synthetic_image(
    rng: np.random.Generator, n_birds: int, size: tuple[int, int] = (320, 192)
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A BGR image with ``n_birds`` drawn birds; boxes ``(N,4)`` and keypoints ``(N,9,3)`` (v=2)."""
    w, h = size
    image = np.full((h, w, 3), 60, np.uint8)
    boxes, kps = [], []
    for _ in range(n_birds):
        scale = rng.uniform(40, 70)
        c = rng.uniform([scale, scale], [w - scale, h - scale])
        a = rng.uniform(0, 2 * np.pi)
        rot = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
        pts = c + (LAYOUT * scale) @ rot.T
        cv2.ellipse(
            image,
            tuple(int(v) for v in c),
            (int(scale * 0.45), int(scale * 0.2)),
            np.degrees(a),
            0,
            360,
            (90, 110, 130),
            -1,
        )
        for k in range(NUM_KEYPOINTS):
            cv2.circle(
                image,
                tuple(round(v) for v in pts[k]),
                2,
                tuple(int(v) for v in COLOURS[k]),
                -1,
            )
        lo, hi = pts.min(0) - 4, pts.max(0) + 4
        boxes.append([*lo, *hi])
        kps.append(np.concatenate([pts, np.full((NUM_KEYPOINTS, 1), 2.0)], 1))
    return image, np.array(boxes).reshape(-1, 4), np.array(kps).reshape(-1, NUM_KEYPOINTS, 3)
