"""The canonical keypoint order (3D-POP) and what is derived from it.

Every array of keypoints in this package uses this order unless it says
otherwise; models declare their own order and are mapped to this one with
:func:`reorder`.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

KEYPOINT_NAMES: tuple[str, ...] = (
    "hd_beak",
    "hd_nose",
    "hd_leftEye",
    "hd_rightEye",
    "bp_leftShoulder",
    "bp_rightShoulder",
    "bp_topKeel",
    "bp_bottomKeel",
    "bp_tail",
)
NUM_KEYPOINTS = len(KEYPOINT_NAMES)
INDEX = {name: i for i, name in enumerate(KEYPOINT_NAMES)}

BEAK = INDEX["hd_beak"]
NOSE = INDEX["hd_nose"]
LEFT_EYE = INDEX["hd_leftEye"]
RIGHT_EYE = INDEX["hd_rightEye"]
BOTTOM_KEEL = INDEX["bp_bottomKeel"]
TAIL = INDEX["bp_tail"]

# Left/right pairs, swapped when an image is mirrored.
FLIP_PAIRS: tuple[tuple[int, int], ...] = (
    (INDEX["hd_leftEye"], INDEX["hd_rightEye"]),
    (INDEX["bp_leftShoulder"], INDEX["bp_rightShoulder"]),
)


def _flip_index() -> tuple[int, ...]:
    index = list(range(NUM_KEYPOINTS))
    for a, b in FLIP_PAIRS:
        index[a], index[b] = b, a
    return tuple(index)


# keypoints[:, FLIP_INDEX] relabels an animal seen in a mirrored image (left is right).
FLIP_INDEX = _flip_index()

# Skeleton edges for drawing (index pairs into KEYPOINT_NAMES).
SKELETON: tuple[tuple[int, int], ...] = (
    (BEAK, NOSE),
    (NOSE, LEFT_EYE),
    (NOSE, RIGHT_EYE),
    (LEFT_EYE, RIGHT_EYE),
    (NOSE, INDEX["bp_topKeel"]),
    (INDEX["bp_topKeel"], INDEX["bp_leftShoulder"]),
    (INDEX["bp_topKeel"], INDEX["bp_rightShoulder"]),
    (INDEX["bp_leftShoulder"], TAIL),
    (INDEX["bp_rightShoulder"], TAIL),
    (INDEX["bp_topKeel"], BOTTOM_KEEL),
    (BOTTOM_KEEL, TAIL),
)

# Order used by the upstream 3D-MuPPET KeypointRCNN checkpoints.
UPSTREAM_KEYPOINTRCNN_ORDER: tuple[str, ...] = (
    "hd_beak",
    "hd_leftEye",
    "hd_rightEye",
    "hd_nose",
    "bp_leftShoulder",
    "bp_rightShoulder",
    "bp_topKeel",
    "bp_bottomKeel",
    "bp_tail",
)


def reorder_index(source_order: Sequence[str]) -> np.ndarray:
    """Indices ``idx`` such that ``source[..., idx, :]`` is in canonical order.

    Raises ``ValueError`` naming the missing or unknown keypoints when
    ``source_order`` is not a permutation of :data:`KEYPOINT_NAMES`.
    """
    source = list(source_order)
    missing = [n for n in KEYPOINT_NAMES if n not in source]
    unknown = [n for n in source if n not in INDEX]
    if missing or unknown or len(source) != NUM_KEYPOINTS:
        raise ValueError(
            f"keypoint order {source} is not a permutation of the canonical order "
            f"{list(KEYPOINT_NAMES)} (missing: {missing}, unknown: {unknown})"
        )
    return np.array([source.index(n) for n in KEYPOINT_NAMES], dtype=np.intp)


def reorder(keypoints: np.ndarray, source_order: Sequence[str]) -> np.ndarray:
    """Return ``keypoints`` (``(..., K, D)``) reordered from ``source_order`` to canonical."""
    return keypoints[..., reorder_index(source_order), :]
