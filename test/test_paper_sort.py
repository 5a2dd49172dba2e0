"""Paper mode fed as upstream: its SORT's rules, its failures, and how eval reports them."""

from __future__ import annotations

import numpy as np
from bird_shapes import RIG
from test_paper import views_of

from muppet3d_ros.core.detections import TRACK_ID_NONE, Detections
from muppet3d_ros.core.identity import IdentityConfig, IdentityManager
from muppet3d_ros.core.paper import PaperMatcher
from muppet3d_ros.core.paper_sort import PaperSort, associate_paper
from muppet3d_ros.core.sort import Sort, SortConfig, associate
from muppet3d_ros.eval.offline import scored_window

KP = np.ones((1, 9, 3))


def frame(boxes: list[list[float]], scores: list[float] | None = None) -> Detections:
    n = len(boxes)
    return Detections(
        np.array(boxes, float).reshape(n, 4),
        np.array(scores if scores is not None else [0.9] * n),
        np.repeat(KP, n, axis=0),
    )


def box_at(x: float) -> list[float]:
    return [x, 100.0, x + 50.0, 150.0]


def test_a_track_is_withheld_for_min_hits_frames_after_every_miss_ours_stays_confirmed():
    paper, ours = PaperSort(2, SortConfig(max_age=10)), Sort(SortConfig(max_age=10))
    other = box_at(400.0)
    reported = {"paper": [], "ours": []}
    for t in range(12):
        boxes = [other] if t == 6 else [box_at(10.0 + t), other]  # bird 0 missed at frame 6
        for name, tracker in (("paper", paper), ("ours", ours)):
            out = tracker.update(frame(boxes))
            reported[name].append(bool((out.track_ids >= 0)[0]) if t != 6 else None)
    # After the miss the streak restarts: withheld at 7 and 8, reported from 9 on.
    assert reported["paper"][7:] == [False, False, True, True, True]
    assert reported["ours"][7:] == [True] * 5


def test_frames_without_detections_are_not_updates_and_only_the_top_n_are_tracked():
    tracker = PaperSort(2, SortConfig(max_age=3))
    first = tracker.update(frame([box_at(10.0), box_at(200.0), box_at(400.0)], [0.9, 0.2, 0.8]))
    assert first.boxes[:, 0].tolist() == [10.0, 400.0]  # the lowest score is dropped
    for _ in range(20):  # far beyond max_age: upstream never calls update on these
        empty = tracker.update(frame([]))
        assert len(empty) == 0
    again = tracker.update(frame([box_at(10.0), box_at(400.0)]))
    assert again.track_ids.tolist() == first.track_ids.tolist()
    assert tracker.frame_count == 2


def test_the_assignment_drops_low_iou_pairs_after_it_as_sort_does():
    # Over all pairs the optimum is (0, 0) + (1, 1); (1, 1) is then under the gate and
    # dropped. Ours gates first and pairs detection 0 with prediction 1.
    ious = np.array([[0.6, 0.7], [0.0, 0.2]])
    assert associate_paper(ious, 0.3).tolist() == [[0, 0]]
    assert associate(ious, 0.3).tolist() == [[0, 1]]
    assert associate_paper(np.array([[0.5, 0.0], [0.0, 0.4]]), 0.3).tolist() == [[0, 0], [1, 1]]


def test_withheld_detections_reach_the_matching_without_a_track_id():
    tracker = PaperSort(2, SortConfig(min_hits=3))
    for t in range(4):
        out = tracker.update(frame([box_at(10.0 + t)]))
    out = tracker.update(frame([box_at(14.0), box_at(600.0)]))  # a new track after warm-up
    assert len(out) == 2 and out.track_ids[1] == TRACK_ID_NONE and out.track_ids[0] > 0
    # The reported track hands on its filtered box (lagging the moving box), the withheld none.
    assert np.isnan(out.track_boxes[1]).all()
    assert 10.0 < out.track_boxes[0, 0] < 14.0
    assert np.allclose(out.track_boxes[0, 1:], box_at(14.0)[1:], atol=0.5)


def linked(link: str, filtered: dict[int, list[float]]) -> tuple[dict, dict]:
    """Frame 0 of three birds in every camera, cam0's tracks' filtered boxes as given:
    cam0's detection and track of each bird (known by its detection in cam1, exact there)."""
    views = views_of({cam: [0, 1, 2] for cam in RIG.names})
    for track, box in filtered.items():
        views["cam0"].track_boxes[track] = box
    matcher = PaperMatcher(3, link=link)
    rows = matcher.step(RIG, views)
    bird = dict(rows["cam1"])
    assert sorted(bird.values()) == [0, 1, 2]
    return (
        {bird[g]: j for g, j in rows["cam0"].items()},
        {bird[g]: t for g, t in matcher.bound["cam0"].items()},
    )


def test_box_sum_links_take_the_nearest_sum_and_may_grab_a_neighbours_box():
    boxes = views_of({"cam0": [0, 1, 2]})["cam0"].boxes
    sums = boxes.sum(axis=1)  # 939.2, 1068.7, 1240.9
    # Bird 0's filtered box has drifted 60 % of the way to bird 1's box sum: bird 0's
    # detection still finds its own track (nearest track sum), and that track then finds
    # bird 1's detection (nearest detection sum), as upstream ties them.
    drifted = boxes[0] + 0.6 * (sums[1] - sums[0]) / 4
    assert linked("box_sum", {0: drifted}) == ({0: 1, 1: 1, 2: 2}, {0: 0, 1: 1, 2: 2})
    assert linked("track_id", {0: drifted}) == ({0: 0, 1: 1, 2: 2}, {0: 0, 1: 1, 2: 2})
    # Equal distances go to the newest track (upstream lists SORT's tracks newest first):
    # detection 0 (sum rounded 939) is 5 from tracks 0 and 2 and takes track 2; bird 2's
    # detection is nearest track 1, so two birds share track 1 and bird 1's detection.
    tie = {0: [0, 0, 0, 934.0], 1: [0, 0, 0, 1069.0], 2: [0, 0, 0, 944.0]}
    assert linked("box_sum", tie) == ({0: 0, 1: 1, 2: 1}, {0: 2, 1: 1, 2: 1})


def test_upstream_failures_are_reported_with_frame_and_reason_and_the_run_stops():
    # Frame 0: no two cameras see the same number of birds: upstream finds no clusters
    # and raises at MatchDict[cam].
    matcher = PaperMatcher(3)
    rows = matcher.step(RIG, views_of({"cam0": [0, 1, 2], "cam1": [0, 1], "cam2": [0]}))
    assert matcher.failure is not None and matcher.failure.frame == 0
    assert "same number of detections" in matcher.failure.reason
    assert "fails on this sequence at frame 0" in str(matcher.failure)
    assert all(not r for r in rows.values())
    every = views_of({cam: [0, 1, 2] for cam in RIG.names})
    assert all(not r for r in matcher.step(RIG, every).values())
    assert matcher.failure.frame == 0 and not any(matcher.bound.values())

    # Frame 0 binds cam0-cam2; cam3 misses bird 2. Frame 1: cam3 sees all, but the
    # reference camera (cam1, as Eval_KPRCNN) has lost bird 0's detection, whose
    # track upstream then looks up in the reference's SORT output and raises.
    mgr = IdentityManager(RIG, IdentityConfig(mode="paper", num_animals=3))
    mgr._paper = PaperMatcher(3, reference_camera=1)
    mgr.associate(0, views_of({"cam0": [0, 1, 2], "cam1": [0, 1, 2], "cam2": [0, 1, 2]}))
    assert mgr.paper_failure is None and not mgr._paper.all_matched
    seen = {"cam0": [0, 1, 2], "cam1": [1, 2], "cam2": [0, 1, 2], "cam3": [0, 1, 2]}
    mgr.associate(33_000_000, views_of(seen))
    assert mgr.paper_failure is not None and mgr.paper_failure.frame == 1
    assert "reference camera cam1" in mgr.paper_failure.reason


def test_eval_labels_partial_scores_and_a_restart():
    failure = PaperMatcher(3)
    failure.step(RIG, views_of({"cam0": [0, 1, 2], "cam1": [0, 1]}))
    text = scored_window(0, 0, 300, failure.failure)
    assert "upstream's method fails on this sequence at frame 0" in text and "partial" in text
    both = scored_window(90, 120, 300, failure.failure)
    assert "frames 90-119 of 300 only" in both and "restarted at frame 90" in both
    assert scored_window(0, 300, 300, None) == ""


def test_the_offline_pipeline_feeds_paper_mode_as_upstream_and_records_its_failure():
    from muppet3d_ros.core.paper_sort import PaperCameraTracker
    from muppet3d_ros.offline.pipeline import Pipeline, PipelineConfig

    pipe = Pipeline(RIG, RIG.names, PipelineConfig(mode="paper", num_animals=3))
    assert all(isinstance(t, PaperCameraTracker) for t in pipe.trackers.values())
    seen = {"cam0": [0, 1, 2], "cam1": [0, 1], "cam2": [0], "cam3": []}
    for stamp in (0, 33_000_000):
        for det in views_of(seen).values():
            det.stamp_ns = stamp
            det.track_ids[:] = TRACK_ID_NONE  # raw detector output
            pipe.push(det)
    pipe.finish()
    result = pipe.result
    assert result.paper_failure is not None and result.paper_failure.frame == 0
    assert result.paper_failure_ns == 0
    assert any("fails on this sequence at frame 0" in p for p in result.problems)
