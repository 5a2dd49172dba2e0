"""Drawing detections and poses on camera images (contact sheets, demo pictures)."""

from __future__ import annotations

import cv2
import numpy as np

from .core.detections import Detections
from .core.keypoints import PIGEON, Skeleton

_COLORS = np.array(
    [[60, 180, 255], [255, 120, 40], [90, 220, 90], [230, 80, 230], [40, 40, 230],
     [230, 230, 40], [160, 100, 40], [40, 160, 160], [200, 200, 200], [120, 40, 160]]
)  # fmt: skip


def draw_detections(image: np.ndarray, det: Detections, skeleton: Skeleton = PIGEON) -> np.ndarray:
    """``image`` with the detections drawn on it (a copy): keypoints, ``skeleton``'s edges, boxes.

    ``det``'s keypoints must be in ``skeleton``'s order.
    """
    out = image.copy()
    scale = max(1, round(out.shape[1] / 640))
    for k in range(len(det)):
        tid = int(det.track_ids[k])
        color = tuple(int(v) for v in _COLORS[tid % len(_COLORS)]) if tid >= 0 else (255, 255, 255)
        kp = det.keypoints[k]
        for a, b in skeleton.edges:
            if np.isfinite(kp[[a, b], :2]).all():
                pa = tuple(np.round(kp[a, :2]).astype(int))
                pb = tuple(np.round(kp[b, :2]).astype(int))
                cv2.line(out, pa, pb, color, scale, cv2.LINE_AA)
        for x, y, conf in kp:
            if np.isfinite(x) and np.isfinite(y):
                p = (round(x), round(y))
                cv2.circle(out, p, 2 * scale, color, -1 if conf >= 0.5 else scale, cv2.LINE_AA)
        x1, y1, x2, y2 = np.round(det.boxes[k]).astype(int)
        cv2.rectangle(out, (x1, y1), (x2, y2), color, 1)
        if tid >= 0:
            cv2.putText(out, str(tid), (x1, max(y1 - 3, 10)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4 * scale, color, scale, cv2.LINE_AA)  # fmt: skip
    return out
