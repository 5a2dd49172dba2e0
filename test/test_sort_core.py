"""SORT core on scripted scenes with known answers."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import NUM_KEYPOINTS
from muppet3d_ros.core.sort import (
    CameraTracker,
    Sort,
    SortConfig,
    associate,
    boxes_to_z,
    iou_matrix,
    x_to_boxes,
)

SIZE = 40.0


def frame(centres: list[tuple[float, float]], stamp_ns: int = 0) -> Detections:
    """Square boxes at ``centres``; keypoints encode the row index so they can be traced."""
    c = np.asarray(centres, dtype=float).reshape(-1, 2)
    boxes = np.hstack([c - SIZE / 2, c + SIZE / 2])
    n = len(c)
    kp = np.zeros((n, NUM_KEYPOINTS, 3))
    kp[..., 0] = c[:, :1] + np.arange(NUM_KEYPOINTS)
    kp[..., 1] = c[:, 1:] - np.arange(NUM_KEYPOINTS)
    kp[..., 2] = 0.5
    return Detections(boxes, np.linspace(0.9, 0.5, n) if n else np.zeros(0), kp, stamp_ns=stamp_ns)


def ids_by_position(out: Detections) -> dict[int, tuple[float, float]]:
    centre = (out.boxes[:, :2] + out.boxes[:, 2:]) / 2
    return {int(i): (float(x), float(y)) for i, (x, y) in zip(out.track_ids, centre, strict=True)}


def test_box_state_round_trip_and_iou_known_values() -> None:
    boxes = np.array([[0.0, 0.0, 10.0, 20.0], [5.0, 0.0, 15.0, 20.0]])
    np.testing.assert_allclose(boxes_to_z(boxes)[0], [5.0, 10.0, 200.0, 0.5])
    np.testing.assert_allclose(x_to_boxes(boxes_to_z(boxes)), boxes)
    iou = iou_matrix(boxes, boxes)
    np.testing.assert_allclose(iou, [[1.0, 1 / 3], [1 / 3, 1.0]])
    assert iou_matrix(boxes, np.zeros((0, 4))).shape == (2, 0)


def test_assignment_is_gated_before_it_is_optimised() -> None:
    # Greedy or ungated assignment would pair row 0 with column 0 (0.5) and leave
    # row 1 unmatched; the optimum among gated pairs matches both rows.
    ious = np.array([[0.5, 0.45], [0.4, 0.1]])
    pairs = associate(ious, 0.3)
    assert sorted(map(tuple, pairs.tolist())) == [(0, 1), (1, 0)]
    assert len(associate(np.array([[0.2]]), 0.3)) == 0


@pytest.mark.parametrize(("gap", "same_id"), [(10, True), (11, False)])
def test_occlusion_shorter_than_max_age_keeps_the_id(gap: int, same_id: bool) -> None:
    # emit_tentative lets a re-detection that starts a new track through, flagged.
    sort = Sort(SortConfig(max_age=10, emit_tentative=True))
    x = 100.0
    for _ in range(8):
        x += 4.0
        out = sort.update(frame([(x, 200.0)]))
    assert out.track_ids.tolist() == [1]
    for _ in range(gap):
        x += 4.0
        assert len(sort.update(frame([]))) == 0
    x += 4.0
    out = sort.update(frame([(x, 200.0)]))
    assert out.track_ids.tolist() == ([1] if same_id else [2])
    assert out.confirmed.tolist() == [same_id]


def test_crossing_targets_keep_their_ids() -> None:
    sort = Sort()
    seen: dict[int, list[float]] = {1: [], 2: []}
    for f in range(40):
        a = (100.0 + 6.0 * f, 200.0)
        b = (340.0 - 6.0 * f, 210.0)
        rows = [a, b] if f % 2 else [b, a]  # order of detections must not matter
        out = sort.update(frame(rows))
        for tid, (x, _) in ids_by_position(out).items():
            seen[tid].append(x)
    assert set(seen) == {1, 2}
    # Track 1 started as the left-to-right target (first row of frame 0 is b).
    assert np.all(np.diff(seen[1]) < 0) and np.all(np.diff(seen[2]) > 0)
    assert len(seen[1]) == len(seen[2]) == 40


def test_min_hits_holds_back_new_tracks_after_the_warm_up() -> None:
    sort = Sort(SortConfig(min_hits=3))
    shown = []
    for f in range(10):
        centres = [(100.0, 100.0)] + ([(400.0, 400.0)] if f >= 5 else [])
        out = sort.update(frame(centres))
        shown.append(sorted(out.track_ids.tolist()))
    # Frames 1-3 are SORT's warm-up: the first track is reported at once.
    assert shown[:5] == [[1]] * 5
    # Born at frame 5, matched at 6, 7, 8: confirmed at its third match.
    assert shown[5:8] == [[1]] * 3
    assert shown[8:] == [[1, 2]] * 2


def test_tentative_tracks_are_flagged_when_emitted() -> None:
    sort = Sort(SortConfig(min_hits=3, emit_tentative=True))
    for _ in range(5):
        sort.update(frame([(100.0, 100.0)]))
    out = sort.update(frame([(100.0, 100.0), (400.0, 400.0)]))
    assert out.track_ids.tolist() == [1, 2]
    assert out.confirmed.tolist() == [True, False]


def test_confirmation_survives_a_miss() -> None:
    sort = Sort(SortConfig(min_hits=3))
    for _ in range(6):
        sort.update(frame([(100.0, 100.0)]))
    sort.update(frame([]))
    out = sort.update(frame([(100.0, 100.0)]))
    assert out.track_ids.tolist() == [1] and out.confirmed.tolist() == [True]


def test_ids_are_never_reused() -> None:
    sort = Sort(SortConfig(max_age=1, min_hits=0))
    issued: list[int] = []
    for cycle in range(4):
        for _ in range(3):
            out = sort.update(frame([(100.0 + 300 * (cycle % 2), 100.0)]))
        issued.extend(set(out.track_ids.tolist()) - set(issued))
        for _ in range(3):
            sort.update(frame([]))
        if cycle == 1:
            sort.reset()
    assert issued == [1, 2, 3, 4]


@pytest.mark.parametrize(("empty_frames", "alive"), [(10, 1), (11, 0)])
def test_empty_frames_age_tracks(empty_frames: int, alive: int) -> None:
    sort = Sort(SortConfig(max_age=10))
    for _ in range(4):
        sort.update(frame([(100.0, 100.0)]))
    for _ in range(empty_frames):
        sort.update(frame([]))
    assert sort.num_tracks == alive


def test_detections_keep_their_own_boxes_keypoints_and_scores() -> None:
    rng = np.random.default_rng(3)
    sort = Sort()
    base = np.array([[100.0, 100.0], [300.0, 120.0], [500.0, 300.0]])
    ids_left_to_right = None
    for f in range(12):
        centres = base + rng.normal(0.0, 2.0, base.shape) + [3.0 * f, 0.0]
        det = frame([tuple(c) for c in centres[rng.permutation(3)]])
        out = sort.update(det)
        np.testing.assert_array_equal(out.boxes, det.boxes)
        np.testing.assert_array_equal(out.keypoints, det.keypoints)
        np.testing.assert_array_equal(out.scores, det.scores)
        assert sorted(out.track_ids.tolist()) == [1, 2, 3]
        # Each ID stays on the same bird (the birds never swap their x order).
        by_x = out.track_ids[np.argsort(out.boxes[:, 0])].tolist()
        ids_left_to_right = ids_left_to_right or by_x
        assert by_x == ids_left_to_right


def test_camera_tracker_drops_duplicates_and_resets_on_backwards_stamps() -> None:
    tracker = CameraTracker(SortConfig(min_hits=1))
    for k in range(1, 5):
        step = tracker.step(frame([(100.0, 100.0)], stamp_ns=k * 33_000_000))
        assert step.tracks is not None and step.tracks.track_ids.tolist() == [1]
    dup = tracker.step(frame([(100.0, 100.0)], stamp_ns=4 * 33_000_000))
    assert dup.duplicate and dup.tracks is None
    looped = tracker.step(frame([(100.0, 100.0)], stamp_ns=33_000_000))
    assert looped.reset and not looped.duplicate
    assert looped.tracks is not None and looped.tracks.track_ids.tolist() == [2]


def test_camera_tracker_rejects_bad_detections_and_tracks_the_rest() -> None:
    tracker = CameraTracker(SortConfig(min_hits=0))
    det = frame([(100.0, 100.0), (300.0, 300.0), (500.0, 500.0)], stamp_ns=1)
    det.boxes[1, 2] = np.nan
    det.scores[2] = 1.5
    step = tracker.step(det)
    assert [(r.index, r.field) for r in step.rejected] == [(1, "boxes"), (2, "scores")]
    assert step.tracks is not None
    assert step.tracks.track_ids.tolist() == [1]
    np.testing.assert_array_equal(step.tracks.boxes, det.boxes[:1])


def test_bad_config_is_refused_with_the_field_named() -> None:
    with pytest.raises(ValueError, match="iou_threshold"):
        SortConfig(iou_threshold=1.5)
    with pytest.raises(ValueError, match="max_age"):
        SortConfig(max_age=-1)


@settings(max_examples=30, deadline=None)
@given(
    seed=st.integers(0, 2**31 - 1),
    emit=st.booleans(),
    counts=st.lists(st.integers(0, 6), min_size=1, max_size=25),
)
def test_any_sequence_gives_unique_ids_and_own_rows(
    seed: int, emit: bool, counts: list[int]
) -> None:
    rng = np.random.default_rng(seed)
    sort = Sort(SortConfig(max_age=2, min_hits=1, emit_tentative=emit))
    seen_last: dict[int, int] = {}
    for f, n in enumerate(counts):
        centres = rng.uniform(0.0, 300.0, (n, 2))
        det = frame([tuple(c) for c in centres])
        out = sort.update(det)
        ids = out.track_ids.tolist()
        assert len(set(ids)) == len(ids) and all(i >= 1 for i in ids)
        assert len(out) == n or not emit
        same = (out.boxes[:, None, :] == det.boxes[None, :, :]).all(axis=2)
        assert (same.sum(axis=1) >= 1).all()
        for i in ids:
            # An ID gone for longer than max_age + 1 frames is dead and never comes back.
            assert f - seen_last.get(i, f) <= 3
            seen_last[i] = f
