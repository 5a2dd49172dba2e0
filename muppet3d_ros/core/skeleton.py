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

import numpy as np

from .keypoints import PIGEON, Skeleton


@dataclass(frozen=True)
class _BoneTables:
    """Index tables of one skeleton's bones, built once per bank.

    Attributes:
        bones: ``(B, 2)`` every pair of keypoints of one rigid part.
        other: ``(K, P)`` per keypoint its bones' other ends, -1 padded.
        bone: ``(K, P)`` the matching bone indices, -1 padded.
        real: ``(K, P)`` which entries are partners, not padding.
        back_elsewhere: ``[k, p, q]``: partner ``p`` of keypoint ``k`` has a bone
            ``q`` to another keypoint than ``k``.
    """

    bones: np.ndarray
    other: np.ndarray
    bone: np.ndarray
    real: np.ndarray
    back_elsewhere: np.ndarray

    @classmethod
    def of(cls, skeleton: Skeleton) -> _BoneTables:
        bones = skeleton.bones
        num = skeleton.num_keypoints
        lists: list[list[tuple[int, int]]] = [[] for _ in range(num)]
        for index, (a, b) in enumerate(bones):
            lists[a].append((b, index))
            lists[b].append((a, index))
        width = max((len(x) for x in lists), default=0)
        other = np.full((num, width), -1)
        bone = np.full((num, width), -1)
        for k, entries in enumerate(lists):
            for p, (o, b) in enumerate(entries):
                other[k, p], bone[k, p] = o, b
        back = (other[other] != np.arange(num)[:, None, None]) & (other[other] >= 0)
        return cls(bones, other, bone, other >= 0, back)


@dataclass
class SkeletonConfig:
    """Parameters of :class:`SkeletonBank` (SI units, for a pigeon-sized animal).

    The bank multiplies every length by the skeleton's :attr:`~Skeleton.scale`,
    so the same values serve a mouse or a fly.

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
    """Learned bone lengths of many identities; rows follow the caller's identity order.

    The bones are the keypoint pairs of the skeleton's ``rigid_parts``; a
    skeleton without rigid parts has none, and the bank then places nothing.
    """

    def __init__(self, config: SkeletonConfig | None = None, skeleton: Skeleton = PIGEON):
        self.config = config or SkeletonConfig()
        self._tables = _BoneTables.of(skeleton)
        self._scale = skeleton.scale
        nb = len(self._tables.bones)
        self.ids = np.zeros(0, np.int64)
        self.length = np.zeros((0, nb))
        self.samples = np.zeros((0, nb), np.int64)
        # The first min_samples lengths of each bone, whose median starts it.
        self._first = np.zeros((0, nb, self.config.min_samples))

    @property
    def bones(self) -> np.ndarray:
        """``(B, 2)`` keypoint index pairs whose lengths are learned."""
        return self._tables.bones

    def add(self, ids: np.ndarray) -> None:
        """New identities, no bones known yet; rows stay sorted by id."""
        ids = np.asarray(ids, np.int64)
        if not ids.size:
            return
        all_ids = np.concatenate([self.ids, ids])
        order = np.argsort(all_ids, kind="stable")
        self.ids = all_ids[order]
        nb = len(self._tables.bones)
        self.length = np.concatenate([self.length, np.zeros((len(ids), nb))])[order]
        self.samples = np.concatenate([self.samples, np.zeros((len(ids), nb), np.int64)])[order]
        fresh = np.full((len(ids), *self._first.shape[1:]), np.nan)
        self._first = np.concatenate([self._first, fresh])[order]

    def lengths(self, ids: np.ndarray) -> np.ndarray:
        """``(len(ids), B)`` learned lengths of identities in the bank, NaN where not yet used."""
        rows = np.searchsorted(self.ids, np.asarray(ids, np.int64))
        known = self.samples[rows] >= self.config.min_samples
        return np.where(known, self.length[rows], np.nan)

    def remove(self, ids: np.ndarray) -> None:
        if not len(ids):
            return
        keep = ~np.isin(self.ids, ids)
        self.ids, self.length, self.samples = self.ids[keep], self.length[keep], self.samples[keep]
        self._first = self._first[keep]

    def learn(self, points: np.ndarray, num_views: np.ndarray) -> None:
        """Update the lengths from ``(N, K, 3)`` triangulated points and their ``(N, K)`` views."""
        cfg = self.config
        good = np.isfinite(points).all(axis=-1) & (num_views >= cfg.learn_min_views)
        a, b = self._tables.bones[:, 0], self._tables.bones[:, 1]
        seen = good[:, a] & good[:, b]
        if not seen.any():
            return
        clip = cfg.clip_m * self._scale
        d = _norm(points[:, a] - points[:, b])
        n_first = cfg.min_samples
        collect = seen & (self.samples < n_first)
        if collect.any():
            rows, bones = np.nonzero(collect)
            self._first[rows, bones, self.samples[rows, bones]] = d[rows, bones]
        step = np.minimum(np.maximum(d - self.length, -clip), clip)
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
        if not cfg.enabled or not len(points) or not len(self._tables.bones):
            return points, confidence, placed
        t, scale = self._tables, self._scale
        finite = np.isfinite(points).all(axis=-1)
        anchor = finite & (num_views > cfg.few_views)
        check = finite & ~anchor & np.isfinite(predicted).all(axis=-1)
        n, k = np.nonzero(check)
        if not n.size:
            return points, confidence, placed
        # Per checked keypoint q: its partners' positions and the learned lengths.
        others, bones = t.other[k], t.bone[k]  # (Q, P)
        partner = points[n[:, None], others]  # (Q, P, 3)
        lengths = self.length[n[:, None], bones]
        known = (
            t.real[k]
            & (self.samples[n[:, None], bones] >= cfg.min_samples)
            & finite[n[:, None], others]
        )
        resid = np.abs(_norm(points[n, k][:, None] - partner) - lengths)
        # Against well-seen partners, the RMS disagreement decides.
        use = known & anchor[n[:, None], others]
        n_anchor = use.sum(axis=-1)
        by_anchors = n_anchor >= cfg.min_anchors
        rms = np.sqrt(np.where(use, resid * resid, 0.0).sum(-1) / np.maximum(n_anchor, 1))
        # Where few partners are well seen (the whole animal seen by two views), the
        # partners vouch for each other: a keypoint far off disagrees with most of
        # them, a good one only with that one, so the median residual tells them apart.
        peer = ~by_anchors & (known.sum(axis=-1) >= cfg.min_anchors + 1)
        bad = by_anchors & (rms > cfg.tolerance_m * scale)
        if peer.any():
            bad |= peer & (_masked_median(resid, known) > cfg.peer_tolerance_m * scale)
        # A rigid part moves as a whole: a keypoint that jumped from its prediction
        # much farther than its partners did is wrong, even at the right distances
        # from them (a two-view point mirrored across the body keeps its bones).
        moved = _norm(points - predicted)  # NaN where either is missing
        # Partners' distances are >= 0, so only a keypoint that moved more than the
        # bound itself can exceed their median by it.
        max_jump = cfg.max_jump_m * scale
        jumped = np.nonzero(moved[n, k] > max_jump)[0]
        if jumped.size:
            partners_moved = moved[n[jumped, None], others[jumped]]
            moved_known = known[jumped] & np.isfinite(partners_moved)
            median = _masked_median(partners_moved, moved_known)
            bad[jumped] |= moved[n[jumped], k[jumped]] - median > max_jump
        vote = np.nonzero(bad & ~by_anchors)[0]
        if vote.size:
            # A partner vouches when its other bones (not the one to the keypoint
            # judged) agree with the learned lengths.
            nv, ov = n[vote, None, None], others[vote][..., None]  # (V, 1, 1), (V, P, 1)
            far = t.other[others[vote]]  # (V, P, P): the partners' partners
            far_bones = t.bone[others[vote]]
            mask = (
                t.back_elsewhere[k[vote]]
                & (self.samples[nv, far_bones] >= cfg.min_samples)
                & finite[nv, far]
            )
            far_resid = np.abs(_norm(points[nv, ov] - points[nv, far]) - self.length[nv, far_bones])
            vouch = known[vote] & mask.any(axis=-1)
            use[vote] = vouch & (_masked_median(far_resid, mask) <= cfg.peer_tolerance_m * scale)
        bad &= use.sum(axis=-1) >= cfg.min_anchors
        if not bad.any():
            return points, confidence, placed
        n, k = n[bad], k[bad]
        X = _fit_bones(
            predicted[n, k], partner[bad], lengths[bad], use[bad], cfg.prior_std_m * scale, scale
        )
        points = points.copy()
        confidence = confidence.copy()
        points[n, k] = X
        confidence[n, k] *= cfg.placed_confidence
        placed[n, k] = True
        return points, confidence, placed


def _norm(v: np.ndarray) -> np.ndarray:
    """Euclidean length over the last axis (of 3): ``np.linalg.norm``'s sum without its dispatch."""
    return np.sqrt(np.einsum("...i,...i->...", v, v))


def _masked_median(values: np.ndarray, mask: np.ndarray) -> np.ndarray:
    """Median over the last (short) axis of the entries where ``mask``; inf where none.

    Sorted with the masked entries last, the median of ``c`` entries is the mean
    of entries ``(c - 1) // 2`` and ``c // 2``: one comparison per possible
    count, far cheaper than ``np.nanmedian`` on such short axes.
    """
    ordered = np.sort(np.where(mask, values, np.inf), axis=-1)
    count = mask.sum(axis=-1)
    out = np.full(count.shape, np.inf)
    for c in range(1, values.shape[-1] + 1):
        mid = 0.5 * (ordered[..., (c - 1) // 2] + ordered[..., c // 2])
        out = np.where(count == c, mid, out)
    return out


def _fit_bones(
    prior: np.ndarray,
    anchors: np.ndarray,
    lengths: np.ndarray,
    valid: np.ndarray,
    prior_std: float,
    scale: float,
) -> np.ndarray:
    """Points ``(Q, 3)`` at the learned distances from their anchors, near ``prior``.

    Gauss-Newton on ``(|X - A_p| - L_p) / bone_std`` over the valid partners and
    ``(X - prior) / prior_std``, all points at once; ``scale`` sizes the bone std.
    """
    X = prior.copy()
    bone_std = _BONE_STD_M * scale
    eye = np.eye(3) / prior_std**2
    for _ in range(_PLACE_ITERATIONS):
        diff = X[:, None] - anchors
        dist = np.maximum(_norm(diff), 1e-6)
        r = np.where(valid, (dist - lengths) / bone_std, 0.0)  # (Q, P)
        J = np.where(valid[..., None], diff / dist[..., None] / bone_std, 0.0)  # (Q, P, 3)
        H = np.einsum("qpi,qpj->qij", J, J) + eye
        g = np.einsum("qpi,qp->qi", J, r) + (X - prior) / prior_std**2
        X = X - _solve3(H, g)
    return X


def _solve3(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    """``H^-1 g`` for a batch of symmetric positive definite 3 x 3 ``H``, by the adjugate.

    Several times faster than ``np.linalg.solve`` on batches this small; the
    prior term keeps ``H`` well conditioned.
    """
    a, b, c = H[:, 0, 0], H[:, 0, 1], H[:, 0, 2]
    d, e, f = H[:, 1, 1], H[:, 1, 2], H[:, 2, 2]
    adj = np.stack(
        [d * f - e * e, c * e - b * f, b * e - c * d, a * f - c * c, b * c - a * e, a * d - b * b],
        axis=-1,
    )
    det = a * adj[:, 0] + b * adj[:, 1] + c * adj[:, 2]
    inv = adj[:, [0, 1, 2, 1, 3, 4, 2, 4, 5]].reshape(-1, 3, 3) / det[:, None, None]
    return np.einsum("qij,qj->qi", inv, g)
