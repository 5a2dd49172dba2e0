"""No ghost identities: two birds side by side seen by only two cameras at the start."""

from __future__ import annotations

import numpy as np
import pytest
from test_fusion_scenarios import identity_of, print_table

from muppet3d_ros.bench.fusion import run_scenario, score_run
from muppet3d_ros.core.fusion import STATE_TENTATIVE, FusionConfig
from muppet3d_ros.core.identity import IdentityConfig, mean_pose_distance
from muppet3d_ros.sim import sequence
from muppet3d_ros.sim.rig import make_rig
from muppet3d_ros.sim.scenario import Scenario

#: A reported pose farther than this from every bird is a ghost.
GHOST_M = 0.1


def _side_by_side(
    monkeypatch, scenario: Scenario, gap_m: float, walk_m_s: float = 0.0
) -> sequence.SimSequence:
    """The scenario with its two birds standing ``gap_m`` apart along the cam0-cam1 baseline.

    Both birds then lie in one plane with the two camera centres: each bird's
    image in one view lies on the epipolar line of the other's, so pairing
    them across the two views the wrong way round also meets in 3D. With
    ``walk_m_s`` the first bird walks out of that plane from 0.3 s on.
    """
    rig = make_rig(scenario.n_cameras, scenario.width, scenario.height, scenario.seed)
    base = (rig[1].center - rig[0].center)[:2]
    base /= np.linalg.norm(base)
    simulate = sequence.simulate

    def placed(*args, **kwargs):
        motion = simulate(*args, **kwargs)
        offset = np.array([-0.5, 0.5])[:, None] * gap_m * base
        motion.position[:] = offset[None]
        t = np.arange(len(motion.position)) / scenario.fps
        walked = walk_m_s * np.clip(t - 0.3, 0.0, None)
        motion.position[:, 0] += walked[:, None] * np.array([-base[1], base[0]])
        motion.heading[:] = np.arctan2(base[1], base[0]) + np.pi / 2
        return motion

    monkeypatch.setattr(sequence, "simulate", placed)
    return sequence.generate(scenario)


def _ghost_frames(run, start: int = 0) -> int:
    """Frames with a triangulated, reported (not tentative) identity far from every bird.

    A coasting identity (no measurement) drifts on its prediction where one of the
    only two views loses its bird behind the other; that is not a ghost.
    """
    count = 0
    for f, out in enumerate(run.outputs[start:], start):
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


def test_a_ghost_whose_views_part_is_dissolved_and_the_birds_found_again(monkeypatch):
    """Where the height and size checks let a wrong pairing through, the geometry ends it.

    The two birds start in the plane of the two cameras, so both pairings look
    right, then one walks out of it: the ghosts' two views disagree more and
    more, they are dissolved and the freed detections clustered again.
    """
    sc = Scenario(
        n_animals=2, duration_s=4.0, seed=3, dropouts=[("cam2", 0.0, 2.0), ("cam3", 0.0, 2.0)]
    )
    seq = _side_by_side(monkeypatch, sc, 0.3, walk_m_s=0.3)
    lenient = {"min_height_m": -5.0, "max_height_m": 50.0, "min_body_size_m": 0.0}
    rows, runs = {}, {}
    for label, dissolve in (("dissolving", 10), ("never dissolving", 10**6)):
        config = FusionConfig(identity=IdentityConfig(**lenient, dissolve_frames=dissolve))
        runs[label] = run = run_scenario(sc, config, seq=seq)
        rows[label] = {
            "ghost_frames": _ghost_frames(run),
            "ghost_frames_after_1.5s": _ghost_frames(run, int(1.5 * sc.fps)),
            "dissolved": sum("dissolved" in e for o in run.outputs for e in o.events),
            **score_run(run),
        }
    print_table("two birds parting, cam2 and cam3 off for 2 s, lenient founding", rows)
    assert rows["dissolving"]["dissolved"] >= 1
    assert rows["dissolving"]["ghost_frames_after_1.5s"] == 0
    assert rows["never dissolving"]["ghost_frames_after_1.5s"] > 0
    run = runs["dissolving"]
    ids = [identity_of(run, a, int(1.5 * sc.fps)) for a in range(2)]
    assert None not in ids and ids[0] != ids[1]
    assert [identity_of(run, a, seq.n_frames - 1) for a in range(2)] == ids
