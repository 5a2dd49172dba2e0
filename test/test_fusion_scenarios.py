"""Simulated scenes through SORT and fusion, both identity modes side by side.

Each test prints a small table (run pytest with ``-s`` to see it). The full
60 s, 10-bird run is ``MUPPET3D_LONG=1``; the figures it prints are the ones
``muppet3d bench fusion`` reports.
"""

from __future__ import annotations

import math
import os
from dataclasses import replace

import numpy as np
import pytest

from muppet3d_ros.bench.fusion import SimRun, run_scenario, score_run, tracked_views
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.fusion import STATE_TENTATIVE, FusionConfig
from muppet3d_ros.core.identity import mean_pose_distance
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate
from muppet3d_ros.sim.visibility import VISIBLE

MODES = ("first_frame", "reassociate")
MATCH_M = 0.05  # an output is "that bird" within this mean keypoint distance


def config(mode: str) -> FusionConfig:
    base = FusionConfig()
    return replace(base, identity=replace(base.identity, mode=mode))


def both_modes(sc: Scenario, hook=None) -> dict[str, SimRun]:
    seq = generate(sc)
    tracked = tracked_views(seq)
    return {m: run_scenario(sc, config(m), hook=hook, seq=seq, tracked=tracked) for m in MODES}


def print_table(title: str, rows: dict[str, dict]) -> None:
    cols = list(next(iter(rows.values())))
    print(f"\n{title}\n| mode | " + " | ".join(cols) + " |")
    for mode, row in rows.items():
        cells = [f"{v:.4g}" if isinstance(v, float) else str(v) for v in row.values()]
        print(f"| {mode} | " + " | ".join(cells) + " |")


def identity_of(run: SimRun, animal: int, f: int) -> int | None:
    """The reported identity at frame ``f`` that shows GT ``animal`` (index), if any."""
    out = run.outputs[f]
    ok = out.state != STATE_TENTATIVE
    if not ok.any() or not np.isfinite(run.seq.poses3d[f, animal]).any():
        return None
    d = mean_pose_distance(run.seq.poses3d[f, animal][None], out.keypoints[ok])[0]
    if not np.isfinite(d).any() or np.nanmin(d) > MATCH_M:
        return None
    return int(out.ids[ok][np.nanargmin(d)])


def first_two_view_frame(run: SimRun, animal: int) -> int:
    seen = np.isfinite(run.seq.boxes[:, :, animal, 0]).sum(axis=1) >= 2
    return int(np.argmax(seen & run.seq.present[:, animal]))


def test_ten_birds_accuracy_and_identity():
    sc = Scenario(n_animals=10, duration_s=8.0, seed=0)
    runs = both_modes(sc)
    rows = {m: score_run(r) for m, r in runs.items()}
    print_table("10 birds, 8 s, 4 cameras, default noise", rows)
    ours = rows["reassociate"]
    assert ours["mota"] >= 0.95 and ours["idsw"] <= 2
    assert ours["median_mm"] < 15 and ours["pck10"] > 0.9
    assert ours["ids_made"] == 10


@pytest.mark.skipif(not os.environ.get("MUPPET3D_LONG"), reason="60 s run: set MUPPET3D_LONG=1")
def test_ten_birds_sixty_seconds():
    runs = both_modes(Scenario(n_animals=10, duration_s=60.0, seed=0))
    rows = {m: score_run(r) for m, r in runs.items()}
    print_table("10 birds, 60 s, 4 cameras, default noise", rows)
    assert rows["reassociate"]["mota"] >= 0.95 and rows["reassociate"]["idsw"] <= 2


def test_late_entry_gets_its_own_identity_within_one_second():
    sc = Scenario(n_animals=5, duration_s=12.0, seed=4, entries=[(5, 10.0, math.inf)])
    runs = both_modes(sc)
    rows = {}
    for mode, run in runs.items():
        f_seen = first_two_view_frame(run, 4)
        others = {identity_of(run, a, f_seen - 1) for a in range(4)}
        got = next(
            (
                f
                for f in range(f_seen, run.seq.n_frames)
                if identity_of(run, 4, f) not in (None, *others)
            ),
            None,
        )
        delay = math.inf if got is None else (got - f_seen) / sc.fps
        rows[mode] = {"seen_2_views_s": f_seen / sc.fps, "own_id_after_s": delay, **score_run(run)}
    print_table("late entry at 10 s", rows)
    assert rows["reassociate"]["own_id_after_s"] <= 1.0
    assert rows["first_frame"]["own_id_after_s"] == math.inf  # the paper never tracks it


def test_camera_dropout_loses_no_identity():
    sc = Scenario(n_animals=6, duration_s=9.0, seed=5, dropouts=[("cam1", 3.0, 6.0)])
    runs = both_modes(sc)
    rows = {}
    f_before, f_after = int(2.9 * sc.fps), int(7.0 * sc.fps)
    for mode, run in runs.items():
        # The identity showing each bird just before the dropout, and a second after it ends.
        before = [identity_of(run, a, f_before) for a in range(6)]
        after = [identity_of(run, a, f_after) for a in range(6)]
        t0, t1 = run.outputs[f_before].table, run.outputs[-1].table
        rebound = [
            i
            for i in t1
            if t1[i]["tracks"].get("cam1")
            not in (None, t0.get(i, {}).get("tracks", {}).get("cam1"))
        ]
        rows[mode] = {
            "kept": sum(b is not None and b == a for b, a in zip(before, after, strict=True)),
            "cam1_rebound": len(rebound),
            **score_run(run),
        }
    print_table("cam1 drops out 3-6 s", rows)
    for mode in MODES:
        assert rows[mode]["kept"] == 6
    assert rows["reassociate"]["cam1_rebound"] == 6  # the returning camera's new tracks are used
    assert rows["first_frame"]["cam1_rebound"] == 0  # the paper loses that camera for good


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
