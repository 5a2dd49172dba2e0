"""Per-detection validation: every fault is named, good detections pass untouched."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES, NUM_KEYPOINTS
from muppet3d_ros.core.validate import validate_detections


def good(n: int) -> Detections:
    boxes = np.array([[10.0 * i, 0.0, 10.0 * i + 5.0, 8.0] for i in range(n)]).reshape(-1, 4)
    kp = np.random.default_rng(0).uniform(0, 8, (n, NUM_KEYPOINTS, 3))
    kp[..., 2] = 0.7
    kp[:, 0, :2] = np.nan  # a missing keypoint is normal
    kp[:, 0, 2] = 0.0
    return Detections(boxes, np.full(n, 0.8), kp, stamp_ns=42, camera="cam1")


def test_good_and_empty_detections_pass() -> None:
    for n in (0, 3):
        det = good(n)
        out, rejected = validate_detections(det)
        assert rejected == []
        assert len(out) == n and out.stamp_ns == 42 and out.camera == "cam1"
        np.testing.assert_array_equal(out.keypoints, det.keypoints)


def test_each_fault_is_rejected_with_its_field() -> None:
    det = good(8)
    det.boxes[0, 1] = np.inf
    det.boxes[1, 2] = det.boxes[1, 0]  # zero width
    det.boxes[2, 3] = det.boxes[2, 1] - 1.0  # negative height
    det.scores[3] = np.nan
    det.scores[4] = -0.1
    det.keypoints[5, 3, 0] = np.inf
    det.keypoints[6, 4, 1] = np.nan  # x given, y missing
    det.keypoints[7, 2, 2] = 2.0
    out, rejected = validate_detections(det)
    assert len(out) == 0
    fields = [(r.index, r.field) for r in rejected]
    assert fields == [
        (0, "boxes"),
        (1, "boxes"),
        (2, "boxes"),
        (3, "scores"),
        (4, "scores"),
        (5, "keypoints"),
        (6, "keypoints"),
        (7, "keypoints"),
    ]
    assert "zero or negative size" in rejected[1].reason
    assert "infinite" in rejected[0].reason
    assert str(rejected[3]).startswith("detection 3: scores:")


def test_only_bad_rows_are_removed_and_order_is_kept() -> None:
    det = good(4)
    det.scores[1] = 3.0
    out, rejected = validate_detections(det)
    assert [r.index for r in rejected] == [1]
    np.testing.assert_array_equal(out.boxes, det.boxes[[0, 2, 3]])


def test_permuted_keypoint_order_is_reordered() -> None:
    det = good(2)
    names = tuple(reversed(KEYPOINT_NAMES))
    permuted = Detections(det.boxes, det.scores, det.keypoints[:, ::-1], keypoint_names=names)
    out, rejected = validate_detections(permuted)
    assert rejected == []
    assert out.keypoint_names == KEYPOINT_NAMES
    np.testing.assert_array_equal(out.keypoints, det.keypoints)


def test_unknown_keypoint_order_rejects_the_frame() -> None:
    names = (*KEYPOINT_NAMES[:-1], "bp_wing")
    det = good(2)
    odd = Detections(det.boxes, det.scores, det.keypoints, keypoint_names=names)
    out, rejected = validate_detections(odd)
    assert len(out) == 0 and out.keypoints.shape == (0, NUM_KEYPOINTS, 3)
    assert [(r.index, r.field) for r in rejected] == [(0, "keypoint_names"), (1, "keypoint_names")]
    assert "bp_wing" in rejected[0].reason


floats = st.floats(allow_nan=True, allow_infinity=True, width=32)


@settings(max_examples=60, deadline=None)
@given(
    boxes=arrays(np.float64, (5, 4), elements=floats),
    scores=arrays(np.float64, (5,), elements=floats),
    kp=arrays(np.float64, (5, NUM_KEYPOINTS, 3), elements=floats),
)
def test_never_raises_and_what_passes_is_sane(
    boxes: np.ndarray, scores: np.ndarray, kp: np.ndarray
) -> None:
    out, rejected = validate_detections(Detections(boxes, scores, kp))
    assert len(out) + len(rejected) == 5
    assert np.isfinite(out.boxes).all()
    assert (out.boxes[:, 2] > out.boxes[:, 0]).all() and (out.boxes[:, 3] > out.boxes[:, 1]).all()
    assert ((out.scores >= 0) & (out.scores <= 1)).all()
    assert not np.isinf(out.keypoints).any()
