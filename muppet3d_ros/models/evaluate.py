"""2D pose accuracy against ground truth, with the paper's definitions.

A prediction is matched to a ground-truth animal by box IoU (optimal
assignment, IoU >= ``min_iou``). PCK@a counts a visible ground-truth keypoint
as correct when its matched prediction lies within ``a`` times the larger side
of the ground-truth box; keypoints of unmatched animals count as wrong.
Pixel errors (median, mean) are over the matched visible keypoints. PCK10 is
also given per keypoint (``pck10/<name>``, in the order the predictions name
their keypoints, which the ground truth must follow), to show where the misses are.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from scipy.optimize import linear_sum_assignment

from ..core.detections import Detections
from ..core.keypoints import SkeletonError


def box_iou(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """IoU matrix ``(len(a), len(b))`` of x1, y1, x2, y2 boxes."""
    lt = np.maximum(a[:, None, :2], b[None, :, :2])
    rb = np.minimum(a[:, None, 2:], b[None, :, 2:])
    inter = np.clip(rb - lt, 0, None).prod(-1)
    area_a = (a[:, 2:] - a[:, :2]).prod(-1)
    area_b = (b[:, 2:] - b[:, :2]).prod(-1)
    return inter / np.maximum(area_a[:, None] + area_b[None] - inter, 1e-9)


def pose_accuracy(
    predictions: Sequence[Detections],
    gt_boxes: Sequence[np.ndarray],
    gt_keypoints: Sequence[np.ndarray],
    min_iou: float = 0.3,
) -> dict[str, float]:
    """PCK05, PCK10 (overall and per keypoint), median/mean pixel error, detection
    recall and precision.

    ``gt_keypoints[i]`` is ``(N, K, 3)`` in the predictions' keypoint order, with
    visibility (>= 2 visible, COCO) or confidence (1 visible, simulator) in the last
    column: > 0.5 means visible.
    """
    names = _keypoint_names(predictions, gt_keypoints)
    errors, thresholds, kp_index, n_missed_kp = [], [], [], 0
    missed_per_kp = np.zeros(len(names), int)
    n_gt = n_pred = n_match = 0
    for det, boxes, kps in zip(predictions, gt_boxes, gt_keypoints, strict=True):
        boxes = np.asarray(boxes, np.float64).reshape(-1, 4)
        kps = np.asarray(kps, np.float64)
        visible = (kps[..., 2] > 0.5) & np.isfinite(kps[..., 0])
        n_gt += len(boxes)
        n_pred += len(det)
        rows = cols = np.zeros(0, int)
        if len(det) and len(boxes):
            iou = box_iou(boxes, det.boxes)
            rows, cols = linear_sum_assignment(-iou)
            ok = iou[rows, cols] >= min_iou
            rows, cols = rows[ok], cols[ok]
        n_match += len(rows)
        unmatched = np.setdiff1d(np.arange(len(boxes)), rows)
        n_missed_kp += int(visible[unmatched].sum())
        missed_per_kp += visible[unmatched].sum(axis=0).astype(int)
        if len(rows):
            d = np.linalg.norm(det.keypoints[cols, :, :2] - kps[rows, :, :2], axis=-1)
            side = (boxes[rows, 2:] - boxes[rows, :2]).max(-1)
            v = visible[rows]
            d = np.where(np.isfinite(d), d, np.inf)
            errors.append(d[v])
            thresholds.append(np.broadcast_to(side[:, None], v.shape)[v])
            kp_index.append(np.nonzero(v)[1])
    err = np.concatenate(errors) if errors else np.zeros(0)
    thr = np.concatenate(thresholds) if thresholds else np.zeros(0)
    kp = np.concatenate(kp_index) if kp_index else np.zeros(0, int)
    total = len(err) + n_missed_kp
    finite = err[np.isfinite(err)]
    hit = err <= 0.1 * thr
    per_kp = {
        f"pck10/{name}": float(hit[kp == k].sum() / max((kp == k).sum() + missed_per_kp[k], 1))
        for k, name in enumerate(names)
    }
    return {
        "pck05": float((err <= 0.05 * thr).sum() / max(total, 1)),
        "pck10": float((err <= 0.1 * thr).sum() / max(total, 1)),
        "median_px": float(np.median(finite)) if len(finite) else float("nan"),
        "mean_px": float(np.mean(finite)) if len(finite) else float("nan"),
        "recall": n_match / max(n_gt, 1),
        "precision": n_match / max(n_pred, 1),
        "keypoints": int(total),
        "animals": int(n_gt),
        **per_kp,
    }


def _keypoint_names(
    predictions: Sequence[Detections], gt_keypoints: Sequence[np.ndarray]
) -> tuple[str, ...]:
    """The one keypoint order of all predictions, checked against the ground truth's size."""
    orders = {tuple(det.keypoint_names) for det in predictions}
    if len(orders) > 1:
        raise SkeletonError(
            f"predictions come in {len(orders)} keypoint orders; score one skeleton at a time"
        )
    names = orders.pop() if orders else ()
    for i, kps in enumerate(gt_keypoints):
        k = np.shape(kps)[1] if np.ndim(kps) == 3 else None
        if k is not None and k != len(names):
            raise SkeletonError(
                f"ground truth of image {i} has {k} keypoints, the predictions "
                f"{len(names)} ({list(names)}); give both in one skeleton's order"
            )
    return names
