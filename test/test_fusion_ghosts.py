"""No ghost identities: two birds side by side seen by only two cameras at the start."""

from __future__ import annotations

import numpy as np
import pytest
from test_fusion_scenarios import identity_of, print_table

from muppet3d_ros.bench.fusion import run_scenario, score_run
from muppet3d_ros.core.fusion import STATE_TENTATIVE
from muppet3d_ros.core.identity import mean_pose_distance
from muppet3d_ros.sim import sequence
from muppet3d_ros.sim.rig import make_rig
from muppet3d_ros.sim.scenario import Scenario

#: A reported pose farther than this from every bird is a ghost.
GHOST_M = 0.1


def _side_by_side(monkeypatch, scenario: Scenario, gap_m: float) -> sequence.SimSequence:
    """The scenario with its two birds standing ``gap_m`` apart along the cam0-cam1 baseline.

    Both birds then lie in one plane with the two camera centres: each bird's
    image in one view lies on the epipolar line of the other's, so pairing
    them across the two views the wrong way round also meets in 3D.
    """
    rig = make_rig(scenario.n_cameras, scenario.width, scenario.height, scenario.seed)
    base = (rig[1].center - rig[0].center)[:2]
    base /= np.linalg.norm(base)
    simulate = sequence.simulate

    def placed(*args, **kwargs):
        motion = simulate(*args, **kwargs)
        offset = np.array([-0.5, 0.5])[:, None] * gap_m * base
        motion.position[:] = offset[None]
        motion.heading[:] = np.arctan2(base[1], base[0]) + np.pi / 2
        return motion

    monkeypatch.setattr(sequence, "simulate", placed)
    return sequence.generate(scenario)


def _ghost_frames(run) -> int:
    """Frames with a triangulated, reported (not tentative) identity far from every bird.

    A coasting identity (no measurement) drifts on its prediction where one of the
    only two views loses its bird behind the other; that is not a ghost.
    """
    count = 0
    for f, out in enumerate(run.outputs):
        ok = (out.state != STATE_TENTATIVE) & (out.num_views > 0).any(axis=1)
        if not ok.any():
            continue
        d = mean_pose_distance(out.keypoints[ok], run.seq.poses3d[f])
        count += int((np.nan_to_num(np.nanmin(d, axis=1), nan=np.inf) > GHOST_M).any())
    return count


@pytest.mark.parametrize("seed", [3, 8])
def test_two_birds_two_views_found_right_and_no_ghost(monkeypatch, seed):
    sc = Scenario(
        n_animals=2,
        duration_s=4.0,
        seed=seed,
        dropouts=[("cam2", 0.0, 2.0), ("cam3", 0.0, 2.0)],
    )
    seq = _side_by_side(monkeypatch, sc, 0.3)
    run = run_scenario(sc, seq=seq)
    second = int(sc.fps)
    ids = [identity_of(run, a, second) for a in range(2)]
    rows = {
        "two views": {"ghost_frames": _ghost_frames(run), "ids_at_1s": str(ids), **score_run(run)}
    }
    print_table("two birds 0.3 m apart, cam2 and cam3 off for 2 s", rows)
    assert None not in ids and ids[0] != ids[1]
    # The same identities to the end, and none anywhere else.
    assert [identity_of(run, a, seq.n_frames - 1) for a in range(2)] == ids
    assert rows["two views"]["ghost_frames"] == 0
