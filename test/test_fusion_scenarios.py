"""Simulated scenes through SORT and fusion, both identity modes side by side.

Each test prints a small table (run pytest with ``-s`` to see it). The full
60 s, 10-bird run is ``MUPPET3D_LONG=1``; the figures it prints are the ones
``muppet3d bench fusion`` reports.
"""

from __future__ import annotations

import os
from dataclasses import replace

import numpy as np
import pytest

from muppet3d_ros.bench.fusion import SimRun, run_scenario, score_run, tracked_views
from muppet3d_ros.core.fusion import STATE_TENTATIVE, FusionConfig
from muppet3d_ros.core.identity import mean_pose_distance
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate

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
