"""Simulated faults in both modes: an injected ID switch, birds absent at first (`-s` prints)."""

from __future__ import annotations

import math

import numpy as np
from test_fusion_scenarios import MODES, both_modes, config, identity_of, print_table

from muppet3d_ros.bench.fusion import run_scenario, score_run, tracked_views
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate
from muppet3d_ros.sim.visibility import VISIBLE


def nearest_detection(det: Detections, gt_xy: np.ndarray) -> int:
    d = np.nanmean(np.linalg.norm(det.keypoints[:, :, :2] - gt_xy[None], axis=-1), axis=1)
    return int(np.nanargmin(d))


def test_injected_id_switch_is_detected_and_repaired():
    sc = Scenario(n_animals=6, duration_s=6.0, seed=6)
    f0, cam = int(2.0 * sc.fps), "cam2"
    seq = generate(sc)
    c = seq.rig.index(cam)
    # The first two birds that cam2 sees well at the moment of the swap.
    visible = (seq.visibility[f0, c] == VISIBLE).sum(axis=1) >= 6
    birds = tuple(int(b) for b in np.nonzero(visible)[0][:2])
    original: dict[int, int] = {}  # bird -> its cam2 track just before the swap

    def hook(t: int, views: dict[str, Detections]) -> None:
        det = views.get(cam)
        if det is None or t < f0:
            return
        if not original:
            for bird in birds:
                original[bird] = int(
                    det.track_ids[nearest_detection(det, seq.keypoints2d[t, c, bird])]
                )
        a, b = original[birds[0]], original[birds[1]]
        det.track_ids = np.where(
            det.track_ids == a, b, np.where(det.track_ids == b, a, det.track_ids)
        )

    tracked = tracked_views(seq)
    rows = {}
    for mode in MODES:
        original.clear()
        run = run_scenario(sc, config(mode), hook=hook, seq=seq, tracked=tracked)
        detected = [
            f
            for f in range(f0, seq.n_frames)
            for e in run.outputs[f].events
            if e.startswith(f"unbound {cam}:") and "switch detected" in e
        ]
        ident = [identity_of(run, bird, f0 - 1) for bird in birds]
        # Repaired: each bird keeps its identity, now bound to the track it carries after the swap.
        carries = {birds[0]: original[birds[1]], birds[1]: original[birds[0]]}
        repaired = next(
            (
                f
                for f in range(f0, seq.n_frames)
                if all(
                    identity_of(run, bird, f) == i
                    and run.outputs[f].table.get(i, {}).get("tracks", {}).get(cam) == carries[bird]
                    for bird, i in zip(birds, ident, strict=True)
                )
            ),
            None,
        )
        rows[mode] = {
            "detected_after_s": (detected[0] - f0) / sc.fps if detected else math.inf,
            "repaired_after_s": math.inf if repaired is None else (repaired - f0) / sc.fps,
            **score_run(run),
        }
    print_table(f"{cam} swaps the tracks of birds {birds} from 2 s on", rows)
    assert rows["reassociate"]["detected_after_s"] <= 0.5
    assert rows["reassociate"]["repaired_after_s"] <= 0.5
    assert rows["reassociate"]["idsw"] <= 1
    assert rows["first_frame"]["detected_after_s"] == math.inf


def test_birds_absent_in_the_first_frame_are_tracked_once_they_appear():
    sc = Scenario(
        n_animals=5, duration_s=6.0, seed=7, entries=[(4, 1.0, math.inf), (5, 2.0, math.inf)]
    )
    runs = both_modes(sc)
    rows = {}
    for mode, run in runs.items():
        late = (3, 4)
        tracked_share = [
            np.mean(
                [
                    identity_of(run, a, f) is not None
                    for f in range(int(3.5 * sc.fps), run.seq.n_frames)
                ]
            )
            for a in late
        ]
        rows[mode] = {"late_tracked_share": float(min(tracked_share)), **score_run(run)}
    print_table("birds 4 and 5 enter at 1 s and 2 s", rows)
    assert rows["reassociate"]["late_tracked_share"] >= 0.95
    assert rows["first_frame"]["late_tracked_share"] == 0.0
    assert rows["reassociate"]["mota"] > rows["first_frame"]["mota"]
