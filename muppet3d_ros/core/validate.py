"""Per-detection validation of :class:`Detections`, shared by the pose, tracker and fusion stages.

Bad input never raises and is never dropped silently: each rejected detection
comes back as a :class:`Rejection` naming the field and what is wrong with it,
so a node can log it and count it. Empty arrays are a normal frame, not an error.

What is checked, per detection:

- ``boxes``: all four corners finite, ``x2 > x1`` and ``y2 > y1``;
- ``scores``: finite and in ``[0, 1]``;
- ``keypoints``: ``x, y`` finite or NaN together (NaN = missing), never
  infinite; confidence finite and in ``[0, 1]``.

Per message: ``keypoint_names`` must be a permutation of the expected order.
A permutation is reordered to it (a model's order is a declared property, not
an error); anything else rejects every detection of the frame.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .detections import Detections
from .keypoints import KEYPOINT_NAMES


@dataclass(frozen=True)
class Rejection:
    """One detection refused by :func:`validate_detections`.

    Attributes:
        index: position of the detection in the input arrays (-1 for the whole frame).
        field: the offending field (``boxes``, ``scores``, ``keypoints``, ``keypoint_names``).
        reason: what is wrong and how to fix it, for a log line.
    """

    index: int
    field: str
    reason: str

    def __str__(self) -> str:
        where = "frame" if self.index < 0 else f"detection {self.index}"
        return f"{where}: {self.field}: {self.reason}"


def _box_problems(boxes: np.ndarray) -> list[tuple[np.ndarray, str]]:
    finite = np.isfinite(boxes).all(axis=1)
    with np.errstate(invalid="ignore"):
        positive = (boxes[:, 2] > boxes[:, 0]) & (boxes[:, 3] > boxes[:, 1])
    return [
        (~finite, "box corner is NaN or infinite; boxes must be finite x1, y1, x2, y2 pixels"),
        (
            finite & ~positive,
            "box has zero or negative size; expected x2 > x1 and y2 > y1 (x1, y1, x2, y2 order)",
        ),
    ]


def _score_problems(scores: np.ndarray) -> list[tuple[np.ndarray, str]]:
    with np.errstate(invalid="ignore"):
        bad = ~np.isfinite(scores) | (scores < 0.0) | (scores > 1.0)
    return [(bad, "score is NaN, infinite or outside [0, 1]; scores must be probabilities")]


def _keypoint_problems(keypoints: np.ndarray) -> list[tuple[np.ndarray, str]]:
    xy, conf = keypoints[..., :2], keypoints[..., 2]
    nan_xy = np.isnan(xy)
    half_missing = (nan_xy[..., 0] != nan_xy[..., 1]).any(axis=1)
    infinite = np.isinf(xy).any(axis=(1, 2))
    with np.errstate(invalid="ignore"):
        bad_conf = (~np.isfinite(conf) | (conf < 0.0) | (conf > 1.0)).any(axis=1)
    return [
        (infinite, "keypoint x or y is infinite; use NaN for both x and y of a missing keypoint"),
        (half_missing, "keypoint has only one of x, y NaN; a missing keypoint has both NaN"),
        (bad_conf, "keypoint confidence is NaN or outside [0, 1]; use 0 for a missing keypoint"),
    ]


def _with_keypoints(
    det: Detections, keep: np.ndarray, order: np.ndarray | None, names: tuple[str, ...]
) -> Detections:
    """``det`` restricted to ``keep``, keypoints taken in ``order`` and declared as ``names``.

    ``order`` None means the keypoints cannot be mapped, which only happens
    when nothing is kept.
    """
    empty = np.zeros((0, len(names), 3))
    keypoints = empty if order is None else det.keypoints[keep][:, order, :]
    return Detections(
        det.boxes[keep],
        det.scores[keep],
        keypoints,
        det.track_ids[keep],
        det.confirmed[keep],
        stamp_ns=det.stamp_ns,
        camera=det.camera,
        frame_id=det.frame_id,
        image_size=det.image_size,
        keypoint_names=names,
    )


def validate_detections(
    det: Detections, expected_names: Sequence[str] = KEYPOINT_NAMES
) -> tuple[Detections, list[Rejection]]:
    """Split ``det`` into its valid detections and the rejected ones.

    Returns the valid detections (input order kept, keypoints in
    ``expected_names`` order, metadata kept) and one :class:`Rejection` per
    refused detection; a detection with several faults is reported once, for
    its first fault in the order boxes, scores, keypoints.
    """
    n = len(det)
    names = tuple(det.keypoint_names)
    expected = tuple(expected_names)
    if names != expected:
        if len(names) != len(expected) or set(names) != set(expected):
            reason = (
                f"keypoint order {list(names)} is not a permutation of {list(expected)}; "
                "publish keypoints in the skeleton's order or declare the model's order"
            )
            rejected = [Rejection(i, "keypoint_names", reason) for i in range(n)]
            return _with_keypoints(det, np.zeros(n, dtype=bool), None, expected), rejected
        order = np.array([names.index(name) for name in expected], dtype=np.intp)
        det = _with_keypoints(det, np.ones(n, dtype=bool), order, expected)
    if n == 0:
        return det, []
    checks = [
        ("boxes", _box_problems(det.boxes)),
        ("scores", _score_problems(det.scores)),
        ("keypoints", _keypoint_problems(det.keypoints)),
    ]
    first_reason: list[tuple[str, str] | None] = [None] * n
    for field_name, problems in checks:
        for mask, reason in problems:
            for i in np.flatnonzero(mask):
                if first_reason[i] is None:
                    first_reason[i] = (field_name, reason)
    rejected = [Rejection(i, *fr) for i, fr in enumerate(first_reason) if fr is not None]
    if not rejected:
        return det, []
    keep = np.array([fr is None for fr in first_reason])
    return det.select(keep), rejected
