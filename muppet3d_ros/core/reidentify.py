"""Which retired identity of a known group an animal that reappears is.

With the group's size known, an animal that comes back after an absence is
one of the retired identities, not a new one. A retired identity fits the
animal when the animal is where it could have walked to since it was last
seen (its last position, the time away and a top speed), and the better the
closer the animal's bone lengths are to the identity's learned ones. Where
the best fit does not beat another by a clear bone-length margin, the others
are returned as rivals: the caller publishes the ambiguity rather than trust
the choice.

Bone lengths measured in the frame an animal comes back are one frame's
worth; between birds a few percent apart in size they may point the wrong
way. Where more than one retired identity could be there, the choice is
provisional: once the animal's bones are learned again over many frames,
:func:`settle` decides again, jointly for every provisional return (two
animals back from overlapping absences share their candidates, and each
identity goes to one of them only).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment


@dataclass
class Departed:
    """A retired identity's last whereabouts.

    Attributes:
        ident: the identity.
        pose: ``(K, 3)`` its last triangulated pose (m), NaN where unknown;
            None where nothing was triangulated.
        last_seen_ns: when it was last triangulated.
        bones: ``(B,)`` its learned bone lengths (m), NaN where not learned.
    """

    ident: int
    pose: np.ndarray | None
    last_seen_ns: int
    bones: np.ndarray


@dataclass(frozen=True)
class Reidentification:
    """The outcome of :func:`reidentify`.

    Attributes:
        ident: the identity that fits best; None where none can be there.
        rivals: identities that fit about as well (the choice is ambiguous when any).
        away_s: how long the chosen identity was unseen.
        moved_m: how far from where it was last seen the animal is now.
        fits: every identity that could be there, the chosen one among them (the
            choice is provisional when there are several: see :func:`settle`).
    """

    ident: int | None
    rivals: tuple[int, ...] = ()
    away_s: float = float("nan")
    moved_m: float = float("nan")
    fits: tuple[int, ...] = ()


@dataclass(frozen=True)
class Settlement:
    """How :func:`settle` decided one provisional return.

    Attributes:
        provisional: the identity the animal was given when it came back.
        ident: the identity it is (the same where the first choice stands).
        mismatch: median relative difference of its learned bones from ``ident``'s.
        rivals: other candidates whose bones fit about as well (still ambiguous when any).
    """

    provisional: int
    ident: int
    mismatch: float
    rivals: tuple[int, ...] = ()


def bone_lengths(pose: np.ndarray, bones: np.ndarray) -> np.ndarray:
    """``(B,)`` lengths of the keypoint pairs ``bones`` ``(B, 2)`` in ``pose`` ``(K, 3)``; NaN
    where an end is unknown."""
    if not len(bones):
        return np.zeros(0)
    return np.linalg.norm(pose[bones[:, 0]] - pose[bones[:, 1]], axis=-1)


def _centre(pose: np.ndarray) -> np.ndarray:
    seen = np.isfinite(pose).all(axis=-1)
    return pose[seen].mean(axis=0) if seen.any() else np.full(3, np.nan)


def _mismatch(lengths: np.ndarray, learned: np.ndarray) -> float:
    """Median relative difference over the bones both know; NaN where none."""
    both = np.isfinite(lengths) & np.isfinite(learned) & (learned > 0)
    if not both.any():
        return float("nan")
    return float(np.median(np.abs(lengths[both] - learned[both]) / learned[both]))


def reidentify(
    pose: np.ndarray,
    stamp_ns: int,
    departed: Sequence[Departed],
    bones: np.ndarray,
    max_speed_m_s: float,
    margin_m: float,
    bone_margin: float,
) -> Reidentification:
    """The departed identity an animal seen at ``pose`` ``(K, 3)`` at ``stamp_ns`` is.

    An identity can be there when the distance between the centres of its last
    pose and ``pose`` is at most ``margin_m + max_speed_m_s * time away`` (an
    identity with no last pose can be anywhere). Among those, the one whose
    learned ``bones`` lengths the animal's differ least from (median relative
    difference) is chosen; any other whose difference is not ``bone_margin``
    larger, or unknown, is a rival. With no bone lengths to compare, the one
    nearest in units of its reach is chosen and every other is a rival.
    """
    here = _centre(pose)
    lengths = bone_lengths(pose, bones)
    fits: list[tuple[Departed, float, float, float]] = []  # (identity, away, moved, reach used)
    for d in departed:
        away = max(0.0, (stamp_ns - d.last_seen_ns) * 1e-9)
        moved = float("nan") if d.pose is None else float(np.linalg.norm(here - _centre(d.pose)))
        reach = margin_m + max_speed_m_s * away
        if not moved <= reach and np.isfinite(moved):
            continue
        fits.append((d, away, moved, (moved / reach) if np.isfinite(moved) else 1.0))
    if not fits:
        return Reidentification(None)
    mismatch = np.array([_mismatch(lengths, d.bones) for d, *_ in fits])
    if np.isfinite(mismatch).any():
        best = int(np.nanargmin(mismatch))
        clear = mismatch >= mismatch[best] + bone_margin  # False where NaN: a rival
    else:
        best = int(np.argmin([f[3] for f in fits]))
        clear = np.zeros(len(fits), bool)
    rivals = tuple(f[0].ident for k, f in enumerate(fits) if k != best and not clear[k])
    d, away, moved, _ = fits[best]
    return Reidentification(d.ident, rivals, away, moved, tuple(f[0].ident for f in fits))


#: Cost of a candidate whose bones cannot be compared: worse than any mismatch
#: a real fit has, so it is taken only where nothing else is left.
_UNCOMPARED = 1.0


def settle(
    learned: Mapping[int, np.ndarray],
    candidates: Mapping[int, Sequence[int]],
    records: Mapping[int, Departed],
    bone_margin: float,
) -> list[Settlement]:
    """Which identity each provisionally restored animal is, on bones learned since it came back.

    Args:
        learned: provisional identity -> ``(B,)`` bone lengths learned since its
            return (NaN where not yet learned).
        candidates: provisional identity -> the identities that could be there
            when it came back (:attr:`Reidentification.fits`, itself among them).
        records: the identities that may be given: the retired ones and each
            provisional identity's own record from before its return (what it
            would go back to); a candidate without a record is taken elsewhere.
        bone_margin: as in :func:`reidentify`: a candidate whose mismatch is
            less than this more than the chosen one's is a rival.

    The animals are assigned to the candidates jointly (least total median
    relative bone-length difference, each identity to one animal at most);
    each can always keep its provisional identity, so every animal gets one.
    """
    members = sorted(learned)
    options = sorted({c for m in members for c in candidates[m] if c in records} | set(members))
    col = {o: k for k, o in enumerate(options)}
    mismatch = np.full((len(members), len(options)), np.nan)
    allowed = np.zeros(mismatch.shape, bool)
    for r, m in enumerate(members):
        for c in {*candidates[m], m}:
            if c in col:
                allowed[r, col[c]] = True
                mismatch[r, col[c]] = _mismatch(learned[m], records[c].bones)
    cost = np.where(allowed, np.where(np.isfinite(mismatch), mismatch, _UNCOMPARED), np.inf)
    rows, cols = linear_sum_assignment(np.where(np.isfinite(cost), cost, 1e9))
    out = []
    for r, k in zip(rows.tolist(), cols.tolist(), strict=True):
        rivals = tuple(
            o
            for j, o in enumerate(options)
            if j != k and allowed[r, j] and not mismatch[r, j] >= mismatch[r, k] + bone_margin
        )
        out.append(Settlement(members[r], options[k], float(mismatch[r, k]), rivals))
    return out
