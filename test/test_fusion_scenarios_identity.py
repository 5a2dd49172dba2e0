"""Simulated identity scenarios in both modes: a late entry, a camera dropout (``-s`` prints)."""

from __future__ import annotations

import math

from test_fusion_scenarios import MODES, both_modes, first_two_view_frame, identity_of, print_table

from muppet3d_ros.bench.fusion import score_run
from muppet3d_ros.sim.scenario import Scenario


def test_late_entry_gets_its_own_identity_within_one_second():
    sc = Scenario(n_animals=3, duration_s=11.5, seed=4, entries=[(3, 10.0, math.inf)])
    runs = both_modes(sc)
    rows = {}
    for mode, run in runs.items():
        f_seen = first_two_view_frame(run, 2)
        others = {identity_of(run, a, f_seen - 1) for a in range(2)}
        got = next(
            (
                f
                for f in range(f_seen, run.seq.n_frames)
                if identity_of(run, 2, f) not in (None, *others)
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
