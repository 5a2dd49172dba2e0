"""2D and 3D pose accuracy as the 3D-MuPPET paper defines it.

RMSE and median of the Euclidean keypoint error, and PCK05 / PCK10: the share
of ground-truth keypoints whose prediction lies within a fraction (0.05, 0.1)
of a per-animal scale. The scale is the largest side of the ground-truth box
in 2D and the largest distance between any two ground-truth keypoints in 3D.

Conventions, chosen so that a method cannot look better by predicting less:

- A ground-truth keypoint that is missing (NaN) is not scored at all.
- A ground-truth keypoint that exists but has no prediction (the animal was
  not matched, or the keypoint is NaN in the prediction) is a *miss*: it counts
  as incorrect for PCK. It has no distance, so RMSE and median are computed
  over the keypoints that have both, and the number of misses is reported
  beside them.

Arrays are ``(F, N, K, D)``: frames, animals, keypoints (the skeleton's order),
``D`` = 2 (pixels) or 3 (metres). Predictions are first aligned to the ground
truth, either by an identity table (:func:`align_by_identity`) or by optimal
assignment on mean keypoint distance (:func:`align_by_assignment`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, fields

import numpy as np
from scipy.optimize import linear_sum_assignment

from muppet3d_ros.core.keypoints import KEYPOINT_NAMES

PCK_FRACTIONS: tuple[float, ...] = (0.05, 0.1)
_UNMATCHABLE = 1e18


def align_by_identity(pred: np.ndarray, pred_ids: np.ndarray, gt_ids: np.ndarray) -> np.ndarray:
    """Predictions reordered so that slot ``n`` holds the prediction of GT animal ``n``.

    Args:
        pred: ``(F, M, K, D)`` predicted keypoints.
        pred_ids: ``(F, M)`` identity of each prediction slot, already mapped to
            ground-truth identities (e.g. through the identity table); negative
            for none.
        gt_ids: ``(N,)`` ground-truth identity of each GT slot.

    Returns:
        ``(F, N, K, D)``; NaN where no prediction carries that identity. A
        prediction identity used twice in one frame is a ``ValueError``.
    """
    pred = np.asarray(pred, dtype=np.float64)
    pred_ids = np.asarray(pred_ids)
    gt_ids = np.asarray(gt_ids).ravel()
    F, M = pred_ids.shape
    if pred.shape[:2] != (F, M):
        raise ValueError(f"pred has shape {pred.shape} but pred_ids has shape {pred_ids.shape}")
    valid = pred_ids >= 0
    ids_sorted = np.sort(np.where(valid, pred_ids, -1 - np.arange(M)), axis=1)
    if (ids_sorted[:, 1:] == ids_sorted[:, :-1]).any():
        frame = int(np.nonzero((ids_sorted[:, 1:] == ids_sorted[:, :-1]).any(axis=1))[0][0])
        raise ValueError(
            f"frame {frame}: one identity is given to two predictions; "
            "an identity table must bind each identity to at most one animal per frame"
        )
    # hit[f, n, m]: prediction m of frame f carries GT identity n.
    hit = (pred_ids[:, None, :] == gt_ids[None, :, None]) & valid[:, None, :]
    has = hit.any(axis=2)
    slot = hit.argmax(axis=2)
    out = np.take_along_axis(pred, slot[:, :, None, None], axis=1)
    out[~has] = np.nan
    return out


def mean_keypoint_distance(gt: np.ndarray, pred: np.ndarray) -> np.ndarray:
    """``(F, N, M)`` mean distance over the keypoints present in both; NaN if none shared."""
    d = np.linalg.norm(gt[:, :, None] - pred[:, None, :], axis=-1)  # (F, N, M, K)
    shared = np.isfinite(d)
    count = shared.sum(axis=-1)
    total = np.where(shared, d, 0.0).sum(axis=-1)
    return np.where(count > 0, total / np.maximum(count, 1), np.nan)


def align_by_assignment(
    gt: np.ndarray, pred: np.ndarray, max_distance: float = np.inf
) -> np.ndarray:
    """Predictions assigned one-to-one to GT animals per frame, minimising mean keypoint distance.

    Uses the Hungarian algorithm (``scipy.optimize.linear_sum_assignment``) on
    :func:`mean_keypoint_distance`. Pairs sharing no keypoint, or farther apart
    than ``max_distance``, are never assigned.

    Returns:
        ``(F, N, K, D)`` predictions in GT slot order; NaN where unassigned.
    """
    gt = np.asarray(gt, dtype=np.float64)
    pred = np.asarray(pred, dtype=np.float64)
    N = gt.shape[1]
    out = np.full_like(gt, np.nan)
    if pred.shape[1] == 0 or N == 0:
        return out
    cost = mean_keypoint_distance(gt, pred)
    allowed = np.isfinite(cost) & (cost <= max_distance)
    cost = np.where(allowed, cost, _UNMATCHABLE)
    for f in np.nonzero(allowed.any(axis=(1, 2)))[0]:
        rows, cols = linear_sum_assignment(cost[f])
        keep = allowed[f, rows, cols]
        out[f, rows[keep]] = pred[f, cols[keep]]
    return out


def scale_2d(gt_boxes: np.ndarray) -> np.ndarray:
    """PCK scale in 2D: the largest side of each GT box ``(..., 4)`` given as ``x1, y1, x2, y2``."""
    b = np.asarray(gt_boxes, dtype=np.float64)
    return np.maximum(np.abs(b[..., 2] - b[..., 0]), np.abs(b[..., 3] - b[..., 1]))


def scale_3d(gt: np.ndarray) -> np.ndarray:
    """PCK scale in 3D: the largest distance between any two present GT keypoints, ``(...,)``.

    NaN where fewer than two keypoints are present.
    """
    gt = np.asarray(gt, dtype=np.float64)
    d = np.linalg.norm(gt[..., :, None, :] - gt[..., None, :, :], axis=-1)
    enough = np.isfinite(gt).all(axis=-1).sum(axis=-1) >= 2
    largest = np.where(np.isfinite(d), d, -np.inf).max(axis=(-2, -1), initial=-np.inf)
    return np.where(enough, largest, np.nan)


@dataclass
class PoseErrors:
    """One row per scored GT keypoint; concatenate rows of several sequences with :meth:`concat`.

    Attributes:
        error: distance to the prediction; NaN for a miss.
        scale: the PCK scale of the animal in that frame.
        keypoint: keypoint index (the skeleton's order).
        num_animals: number of animals the row is grouped under.
    """

    error: np.ndarray
    scale: np.ndarray
    keypoint: np.ndarray
    num_animals: np.ndarray

    @classmethod
    def concat(cls, parts: Sequence[PoseErrors]) -> PoseErrors:
        """All rows of ``parts`` in one set."""
        return cls(*(np.concatenate([getattr(p, f.name) for p in parts]) for f in fields(cls)))


def pose_errors(
    gt: np.ndarray,
    pred_aligned: np.ndarray,
    scale: np.ndarray,
    num_animals: int | np.ndarray | None = None,
) -> PoseErrors:
    """Per-keypoint errors of aligned predictions.

    Args:
        gt: ``(F, N, K, D)`` ground truth, NaN where missing.
        pred_aligned: ``(F, N, K, D)`` predictions in GT slot order (NaN where none).
        scale: ``(F, N)`` PCK scale (:func:`scale_2d` or :func:`scale_3d`).
        num_animals: the group of each row: an int for the whole sequence (e.g.
            3D-POP's ``IndividualNum``), an ``(F,)`` array, or None for the
            number of GT animals present in each frame.
    """
    gt = np.asarray(gt, dtype=np.float64)
    pred_aligned = np.asarray(pred_aligned, dtype=np.float64)
    if gt.shape != pred_aligned.shape:
        raise ValueError(
            f"ground truth {gt.shape} and aligned predictions {pred_aligned.shape} differ; "
            "align predictions with align_by_identity or align_by_assignment first"
        )
    F, N = gt.shape[:2]
    scale = np.broadcast_to(np.asarray(scale, dtype=np.float64), (F, N))
    scored = np.isfinite(gt).all(axis=-1)  # (F, N, K)
    err = np.linalg.norm(pred_aligned - gt, axis=-1)  # NaN where the prediction is missing
    if num_animals is None:
        groups = scored.any(axis=2).sum(axis=1)
    else:
        groups = np.broadcast_to(np.asarray(num_animals, dtype=np.int64), (F,))
    f_idx, n_idx, k_idx = np.nonzero(scored)
    return PoseErrors(
        error=err[f_idx, n_idx, k_idx],
        scale=scale[f_idx, n_idx],
        keypoint=k_idx.astype(np.int64),
        num_animals=np.asarray(groups)[f_idx].astype(np.int64),
    )


def _summary(error: np.ndarray, scale: np.ndarray, fractions: Sequence[float]) -> dict:
    hit = np.isfinite(error)
    e = error[hit]
    out: dict = {
        "count": int(error.size),
        "matched": int(hit.sum()),
        "missed": int((~hit).sum()),
        "rmse": float(np.sqrt(np.mean(e**2))) if e.size else float("nan"),
        "median": float(np.median(e)) if e.size else float("nan"),
    }
    for frac in fractions:
        with np.errstate(invalid="ignore"):
            correct = hit & (error <= frac * scale)
        key = f"pck{round(frac * 100):02d}"
        out[key] = float(correct.mean()) if error.size else float("nan")
    return out


def summarize(
    errors: PoseErrors,
    fractions: Sequence[float] = PCK_FRACTIONS,
    keypoint_names: Sequence[str] = KEYPOINT_NAMES,
) -> dict:
    """RMSE, median, PCK (fractions, as 0..1) overall, per keypoint and per number of animals.

    Returns ``{"overall": {...}, "per_keypoint": {name: {...}}, "per_num_animals":
    {n: {...}}}``; each inner dict has ``count, matched, missed, rmse, median,
    pck05, pck10``. Units of ``rmse`` and ``median`` are those of the input.
    """
    per_kp = {
        name: _summary(errors.error[sel], errors.scale[sel], fractions)
        for k, name in enumerate(keypoint_names)
        if (sel := errors.keypoint == k).any()
    }
    per_n = {
        int(n): _summary(errors.error[sel], errors.scale[sel], fractions)
        for n in np.unique(errors.num_animals)
        if (sel := errors.num_animals == n).any()
    }
    return {
        "overall": _summary(errors.error, errors.scale, fractions),
        "per_keypoint": per_kp,
        "per_num_animals": per_n,
    }


def evaluate_poses(
    gt: np.ndarray,
    pred: np.ndarray,
    *,
    gt_boxes: np.ndarray | None = None,
    match: str = "assignment",
    pred_ids: np.ndarray | None = None,
    gt_ids: np.ndarray | None = None,
    max_distance: float = np.inf,
    num_animals: int | np.ndarray | None = None,
    keypoint_names: Sequence[str] = KEYPOINT_NAMES,
) -> tuple[dict, PoseErrors]:
    """Match, score and summarise one sequence (or one camera view) of poses.

    Args:
        gt: ``(F, N, K, D)`` ground truth (D = 2 pixels, or 3 metres).
        pred: ``(F, M, K, D)`` predictions, NaN where missing.
        gt_boxes: ``(F, N, 4)`` GT boxes ``x1, y1, x2, y2``; required in 2D (PCK scale).
        match: ``"assignment"`` (optimal, mean keypoint distance) or ``"identity"``.
        pred_ids, gt_ids: identities for ``match="identity"``: ``(F, M)`` and ``(N,)``.
        max_distance: gate for ``match="assignment"``, in input units.
        num_animals: grouping, see :func:`pose_errors`.
        keypoint_names: names of the K keypoints, for the per-keypoint summary.

    Returns:
        (:func:`summarize` output, the :class:`PoseErrors` rows for pooling sequences).
    """
    gt = np.asarray(gt, dtype=np.float64)
    dim = gt.shape[-1]
    if match == "identity":
        if pred_ids is None or gt_ids is None:
            raise ValueError("match='identity' needs pred_ids (F, M) and gt_ids (N,)")
        aligned = align_by_identity(pred, pred_ids, gt_ids)
    elif match == "assignment":
        aligned = align_by_assignment(gt, pred, max_distance)
    else:
        raise ValueError(f"unknown match {match!r}; use 'assignment' or 'identity'")
    if dim == 2:
        if gt_boxes is None:
            raise ValueError("2D PCK needs the ground-truth boxes (gt_boxes, (F, N, 4))")
        scale = scale_2d(gt_boxes)
    elif dim == 3:
        scale = scale_3d(gt)
    else:
        raise ValueError(f"keypoints must be 2D or 3D, got D = {dim}")
    errors = pose_errors(gt, aligned, scale, num_animals)
    return summarize(errors, keypoint_names=keypoint_names), errors
