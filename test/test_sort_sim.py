"""SORT on a simulated recording: 10 birds, one camera, 300 frames, default detector noise.

Scored with py-motmetrics (and TrackEval's HOTA) through ``muppet3d_ros.eval.mot``.
Measured on this scene (seed 0): MOTA 0.846, IDF1 0.840, HOTA 0.737, IDS 5,
Frag 368, precision 1.0, recall 0.848, while the detector itself finds 85.8 %
of the ground-truth boxes at IoU 0.5. So tracking loses almost nothing beyond
the detector's misses, every fragmentation is a missed detection (SORT reports
detections only), and every ID switch is a new track for the same bird (a box
that shrinks abruptly as the bird leaves the image edge, or an occlusion
longer than ``max_age``), never a track jumping to another bird: the
invariant the cross-view fusion relies on, checked here directly. Bounds
leave room for changes of the simulated scene.
"""

from __future__ import annotations

import numpy as np
import pytest

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.sort import CameraTracker, iou_matrix
from muppet3d_ros.eval.mot import Tracks, boxes_xyxy_to_xywh, evaluate_mot2d
from muppet3d_ros.sim.noise import noisy_sequence
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


def as_tracks(frames: list[Detections]) -> Tracks:
    return Tracks(
        np.concatenate([np.full(len(d), t) for t, d in enumerate(frames)]),
        np.concatenate([d.track_ids for d in frames]),
        boxes_xyxy_to_xywh(np.concatenate([d.boxes for d in frames])).reshape(-1, 4),
        None,
    )


@pytest.fixture(scope="module")
def scene() -> tuple[list[Detections], list[Detections]]:
    seq = generate(Scenario(n_animals=10, duration_s=10.0, n_cameras=1, seed=0))
    detections = [frame[0] for frame in noisy_sequence(seq)]
    truth = [seq.gt_detections(t, 0) for t in range(seq.n_frames)]
    return detections, truth


def test_sort_tracks_ten_birds_up_to_the_detector_ceiling(scene) -> None:
    detections, truth = scene
    tracker = CameraTracker()
    steps = [tracker.step(d) for d in detections]
    assert all(s.rejected == [] and not s.duplicate and not s.reset for s in steps)
    tracks = [s.tracks for s in steps]

    r = evaluate_mot2d(as_tracks(truth), as_tracks(tracks))
    found = sum(
        int((iou_matrix(g.boxes, d.boxes).max(axis=1, initial=0.0) >= 0.5).sum())
        for g, d in zip(truth, detections, strict=True)
    )
    detector_recall = found / sum(len(g) for g in truth)
    print(
        f"\nSORT sim 10 birds 1 cam 300 frames: MOTA {r['MOTA']:.3f} IDF1 {r['IDF1']:.3f} "
        f"HOTA {r['HOTA']:.3f} IDS {r['IDS']} Frag {r['Frag']} MT {r['MT']} "
        f"precision {r['precision']:.3f} recall {r['recall']:.3f} "
        f"(detector recall {detector_recall:.3f})"
    )
    assert r["MOTA"] >= 0.80
    assert r["IDF1"] >= 0.78
    assert r["IDS"] <= 10
    assert r["Frag"] <= 420
    assert r["MT"] >= 9
    assert r["precision"] >= 0.99  # false-positive detections stay tentative and withheld
    assert r["recall"] >= detector_recall - 0.02

    # No track ever covers two birds: each track ID overlaps (IoU >= 0.5) one animal only.
    birds_of: dict[int, set[int]] = {}
    for g, out in zip(truth, tracks, strict=True):
        iou = iou_matrix(out.boxes, g.boxes)
        if iou.size == 0:
            continue
        best = iou.argmax(axis=1)
        for tid, b, ok in zip(out.track_ids, best, iou.max(axis=1) >= 0.5, strict=True):
            if ok:
                birds_of.setdefault(int(tid), set()).add(int(g.track_ids[b]))
    assert birds_of and all(len(b) == 1 for b in birds_of.values()), birds_of


def test_tracks_are_the_detections_themselves(scene) -> None:
    detections, _ = scene
    tracker = CameraTracker()
    for det in detections[:60]:
        out = tracker.step(det).tracks
        assert out is not None
        # Every output row is one of the frame's own detections, unchanged.
        same = (out.boxes[:, None, :] == det.boxes[None, :, :]).all(axis=2)
        assert same.sum(axis=1).tolist() == [1] * len(out)
        rows = same.argmax(axis=1)
        np.testing.assert_array_equal(out.keypoints, det.keypoints[rows])
        assert len(set(out.track_ids.tolist())) == len(out)
