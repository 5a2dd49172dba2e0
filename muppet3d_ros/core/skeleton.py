"""Skeleton priors: each identity's bone lengths, learned online, place keypoints few views see.

A pigeon's body (shoulders, keels, tail) and head (beak, nose, eyes) are each
nearly rigid, so the distances between keypoints of one part are properties of
the animal. :class:`SkeletonBank` learns them per identity from well-seen
frames (both keypoints triangulated from ``learn_min_views`` views or more) with
the median of its first ``min_samples`` such frames, then a clipped running
mean, which a wrong view now and then cannot drag. A keypoint
triangulated from fewer views (the bottom keel, hidden under the body in most
views) is checked against them: where its distances to the well-seen keypoints
of its part disagree with the learned lengths, it is placed where they agree,
starting from the Kalman prediction and staying close to it (a few Gauss-Newton
steps, all such keypoints at once), and its confidence is lowered.
"""

from __future__ import annotations

from dataclasses import dataclass
from itertools import combinations

import numpy as np

from .keypoints import INDEX, NUM_KEYPOINTS

_PARTS = (
    ("hd_beak", "hd_nose", "hd_leftEye", "hd_rightEye"),
    ("bp_leftShoulder", "bp_rightShoulder", "bp_topKeel", "bp_bottomKeel", "bp_tail"),
)
#: Bones: every pair of keypoints of one rigid part, ``(B, 2)``.
BONES = np.array([(INDEX[a], INDEX[b]) for part in _PARTS for a, b in combinations(part, 2)])


def _partners() -> tuple[np.ndarray, np.ndarray]:
    """Per keypoint its bones' other ends and bone indices, ``(K, P)``, -1 padded."""
    lists: list[list[tuple[int, int]]] = [[] for _ in range(NUM_KEYPOINTS)]
    for bone, (a, b) in enumerate(BONES):
        lists[a].append((b, bone))
        lists[b].append((a, bone))
    width = max(len(x) for x in lists)
    other = np.full((NUM_KEYPOINTS, width), -1)
    bone = np.full((NUM_KEYPOINTS, width), -1)
    for k, entries in enumerate(lists):
        for p, (o, b) in enumerate(entries):
            other[k, p], bone[k, p] = o, b
    return other, bone


_OTHER, _BONE = _partners()
#: ``[k, p, q]``: partner ``p`` of keypoint ``k`` has a bone ``q`` to another keypoint than ``k``.
_BACK_ELSEWHERE = (_OTHER[_OTHER] != np.arange(NUM_KEYPOINTS)[:, None, None]) & (
    _OTHER[_OTHER] >= 0
)


@dataclass
class SkeletonConfig:
    """Parameters of :class:`SkeletonBank` (SI units).

    Attributes:
        enabled: check and place few-view keypoints by the learned bones.
        learn_min_views: views both ends of a bone need in a frame to teach its length.
        min_samples: frames a bone needs before it is used.
        clip_m: largest change one frame may make to a learned length.
        few_views: keypoints triangulated from at most this many views are checked.
        tolerance_m: RMS disagreement with the learned lengths beyond which a
            checked keypoint is placed by the skeleton.
        min_anchors: well-seen partners a keypoint needs to be placed.
        peer_tolerance_m: where a keypoint has fewer than ``min_anchors``
            well-seen partners, the median disagreement with all its partners
            beyond which it is placed (by the partners that agree).
        max_jump_m: a checked keypoint that moved from its Kalman prediction
            this much farther than its partners (median) moved from theirs is
            placed too.
        prior_std_m: how far from the Kalman prediction the placement may go
            (std of that prior, against 5 mm for a bone).
        placed_confidence: factor on the confidence of a placed keypoint.
    """

    enabled: bool = True
    learn_min_views: int = 3
    min_samples: int = 15
    clip_m: float = 0.005
    few_views: int = 2
    tolerance_m: float = 0.012
    min_anchors: int = 2
    peer_tolerance_m: float = 0.03
    max_jump_m: float = 0.05
    prior_std_m: float = 0.02
    placed_confidence: float = 0.3


_BONE_STD_M = 0.005
_PLACE_ITERATIONS = 4


class SkeletonBank:
    """Learned bone lengths of many identities; rows follow the caller's identity order."""

    def __init__(self, config: SkeletonConfig | None = None):
        self.config = config or SkeletonConfig()
        self.ids = np.zeros(0, np.int64)
        self.length = np.zeros((0, len(BONES)))
        self.samples = np.zeros((0, len(BONES)), np.int64)
        # The first min_samples lengths of each bone, whose median starts it.
        self._first = np.zeros((0, len(BONES), self.config.min_samples))

    def add(self, ids: np.ndarray) -> None:
        """New identities, no bones known yet; rows stay sorted by id."""
        ids = np.asarray(ids, np.int64)
        all_ids = np.concatenate([self.ids, ids])
        order = np.argsort(all_ids, kind="stable")
        self.ids = all_ids[order]
        self.length = np.concatenate([self.length, np.zeros((len(ids), len(BONES)))])[order]
        self.samples = np.concatenate([self.samples, np.zeros((len(ids), len(BONES)), np.int64)])[
            order
        ]
        fresh = np.full((len(ids), *self._first.shape[1:]), np.nan)
        self._first = np.concatenate([self._first, fresh])[order]

    def remove(self, ids: np.ndarray) -> None:
        keep = ~np.isin(self.ids, ids)
        self.ids, self.length, self.samples = self.ids[keep], self.length[keep], self.samples[keep]
        self._first = self._first[keep]

    def learn(self, points: np.ndarray, num_views: np.ndarray) -> None:
        """Update the lengths from ``(N, K, 3)`` triangulated points and their ``(N, K)`` views."""
        cfg = self.config
        good = np.isfinite(points).all(axis=-1) & (num_views >= cfg.learn_min_views)
        a, b = BONES[:, 0], BONES[:, 1]
        seen = good[:, a] & good[:, b]
        if not seen.any():
            return
        d = np.linalg.norm(points[:, a] - points[:, b], axis=-1)
        n_first = cfg.min_samples
        collect = seen & (self.samples < n_first)
        if collect.any():
            rows, bones = np.nonzero(collect)
            self._first[rows, bones, self.samples[rows, bones]] = d[rows, bones]
        step = np.clip(d - self.length, -cfg.clip_m, cfg.clip_m)
        rate = 1.0 / np.minimum(self.samples + 1, 50)
        running = seen & (self.samples >= n_first)
        self.length = np.where(running, self.length + rate * step, self.length)
        self.samples = self.samples + seen
        started = collect & (self.samples == n_first)
        if started.any():
            self.length = np.where(started, np.median(self._first, axis=-1), self.length)

    def place(
        self,
        points: np.ndarray,
        num_views: np.ndarray,
        confidence: np.ndarray,
        predicted: np.ndarray,
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Few-view keypoints that disagree with the bones, placed where they agree.

        Args:
            points: ``(N, K, 3)`` triangulated keypoints (NaN where none).
            num_views: ``(N, K)`` views of each.
            confidence: ``(N, K)`` their confidences.
            predicted: ``(N, K, 3)`` the Kalman prediction for this frame (NaN where none).

        Returns:
            Points, confidences (lowered where placed) and ``(N, K)`` whether placed.
        """
        cfg = self.config
        placed = np.zeros(num_views.shape, bool)
        if not cfg.enabled or not len(points):
            return points, confidence, placed
        finite = np.isfinite(points).all(axis=-1)
        anchor = finite & (num_views > cfg.few_views)
        check = finite & ~anchor & np.isfinite(predicted).all(axis=-1)
        if not check.any():
            return points, confidence, placed
        # Every keypoint's distances to its partners against the learned lengths.
        learned = self.samples[:, _BONE] >= cfg.min_samples  # (N, K, P)
        partner = points[:, _OTHER]  # (N, K, P, 3)
        resid = np.linalg.norm(points[:, :, None] - partner, axis=-1) - self.length[:, _BONE]
        known = learned & (_OTHER >= 0)[None] & finite[:, _OTHER] & finite[..., None]
        # Against well-seen partners, the RMS disagreement decides.
        by_anchor = known & anchor[:, _OTHER]
        n_anchor = by_anchor.sum(axis=-1)
        rms = np.sqrt(np.where(by_anchor, resid**2, 0.0).sum(-1) / np.maximum(n_anchor, 1))
        # Where few partners are well seen (the whole animal seen by two views), the
        # partners vouch for each other: a keypoint far off disagrees with most of
        # them, a good one only with that one, so the median residual tells them apart.
        absres = np.abs(resid)
        n_known = known.sum(axis=-1)
        med = _masked_median(absres, known)
        by_anchors = n_anchor >= cfg.min_anchors
        bad = check & np.where(
            by_anchors,
            rms > cfg.tolerance_m,
            (n_known >= cfg.min_anchors + 1) & (med > cfg.peer_tolerance_m),
        )
        # A rigid part moves as a whole: a keypoint that jumped from its prediction
        # much farther than its partners did is wrong, even at the right distances
        # from them (a two-view point mirrored across the body keeps its bones).
        with np.errstate(invalid="ignore"):
            moved = np.linalg.norm(points - predicted, axis=-1)
            partners_moved = _masked_median(moved[:, _OTHER], known & np.isfinite(moved)[:, _OTHER])
        bad |= check & (moved - partners_moved > cfg.max_jump_m)
        use = by_anchor.copy()
        n, k = np.nonzero(bad & ~by_anchors)
        if n.size:
            # A partner vouches when its other bones (not the one to the keypoint
            # judged) agree with the learned lengths.
            others = _OTHER[k]  # (Q, P)
            rows = absres[n[:, None], others]  # (Q, P, P)
            mask = known[n[:, None], others] & _BACK_ELSEWHERE[k]
            vouch = known[n, k] & (mask.sum(-1) >= 1)
            use[n, k] = vouch & (_masked_median(rows, mask) <= cfg.peer_tolerance_m)
        bad &= use.sum(axis=-1) >= cfg.min_anchors
        if not bad.any():
            return points, confidence, placed
        n, k = np.nonzero(bad)
        A = partner[n, k]
        L = self.length[n[:, None], _BONE[k]]
        X = _fit_bones(predicted[n, k], A, L, use[n, k], cfg.prior_std_m)
        points = points.copy()
        confidence = confidence.copy()
        points[n, k] = X
        confidence[n, k] *= cfg.placed_confidence
        placed[n, k] = True
        return points, confidence, placed


def _masked_median(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Median over the last axis of the entries where ``mask``; inf where none."""
    with np.errstate(invalid="ignore"):
        filled = np.where(mask, values, np.nan)
        out = np.full(values.shape[:-1], np.inf)
        some = mask.any(axis=-1)
        out[some] = np.nanmedian(filled[some], axis=-1)
    return out


def _fit_bones(
    prior: np.ndarray, anchors: np.ndarray, lengths: np.ndarray, valid: np.ndarray, prior_std: float
) -> np.ndarray:
    """Points ``(Q, 3)`` at the learned distances from their anchors, near ``prior``.

    Gauss-Newton on ``(|X - A_p| - L_p) / bone_std`` over the valid partners and
    ``(X - prior) / prior_std``, all points at once.
    """
    X = prior.copy()
    eye = np.eye(3) / prior_std**2
    for _ in range(_PLACE_ITERATIONS):
        diff = X[:, None] - anchors
        dist = np.maximum(np.linalg.norm(diff, axis=-1), 1e-6)
        r = np.where(valid, (dist - lengths) / _BONE_STD_M, 0.0)  # (Q, P)
        J = np.where(valid[..., None], diff / dist[..., None] / _BONE_STD_M, 0.0)  # (Q, P, 3)
        H = np.einsum("qpi,qpj->qij", J, J) + eye
        g = np.einsum("qpi,qp->qi", J, r) + (X - prior) / prior_std**2
        X = X - np.linalg.solve(H, g[..., None])[..., 0]
    return X
