"""A simulated rig without a common trigger through the offline pipeline: one set per capture."""

from __future__ import annotations

import numpy as np
import pytest

from muppet3d_ros.core.keypoints import BOTTOM_KEEL, KEYPOINT_NAMES
from muppet3d_ros.offline.pipeline import Pipeline
from muppet3d_ros.sim.noise import noisy_sequence
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate

HEAD_BEAK, HEAD_NOSE = KEYPOINT_NAMES.index("hd_beak"), KEYPOINT_NAMES.index("hd_nose")


def fuse(motion_compensation: bool = True, **rig) -> tuple:
    seq = generate(Scenario(n_animals=5, duration_s=3.0, seed=11, **rig))
    views = [det for frame in noisy_sequence(seq) for det in frame]
    pipeline = Pipeline(seq.rig, seq.rig.names)
    pipeline.fusion.config.motion_compensation = motion_compensation
    for det in sorted(views, key=lambda d: d.stamp_ns):  # as a bag replays them
        pipeline.push(det)
    pipeline.finish()
    return seq, pipeline


def keel_error_mm(seq, outputs) -> float:
    """Median distance of confirmed bottom keels to the nearest ground-truth keel."""
    errors = []
    for out in outputs:
        frame = int(np.argmin(np.abs(seq.stamps_ns - out.stamp_ns)))
        est = out.keypoints[out.state == 1][:, BOTTOM_KEEL]
        gt = seq.poses3d[frame][:, BOTTOM_KEEL]
        errors += list(np.linalg.norm(est[:, None] - gt[None], axis=-1).min(axis=1))
    return 1000 * float(np.median(errors))


@pytest.fixture(scope="module")
def rigs():
    return fuse(), fuse(shutter_offsets_s=[-0.006, 0.0, 0.004, 0.009], stamp_jitter_s=0.0015)


def test_one_frame_set_per_capture(rigs):
    for seq, pipeline in rigs:
        counters = pipeline.sync.counters
        assert len(pipeline.result.outputs) == seq.n_frames
        # The first captures come before the shutter phases are learned.
        assert counters["emitted_complete"] >= seq.n_frames - 5, counters
    _, (_, free) = rigs
    phases = free.sync.capture_phases_s()
    assert [round(1000 * phases[c]) for c in free.cameras] == [-8, -2, 2, 7]


def test_free_running_views_fuse_as_well_as_synchronised_ones(rigs):
    (sync_seq, sync), (free_seq, free) = rigs
    sync_mm = keel_error_mm(sync_seq, sync.result.outputs)
    free_mm = keel_error_mm(free_seq, free.result.outputs)
    assert free_mm < sync_mm + 1.0, (free_mm, sync_mm)


def head_error_mm(seq, outputs) -> float:
    """Median distance of confirmed beaks and noses to the nearest ground truth."""
    errors = []
    for out in outputs:
        frame = int(np.argmin(np.abs(seq.stamps_ns - out.stamp_ns)))
        for k in (HEAD_BEAK, HEAD_NOSE):
            est = out.keypoints[out.state == 1][:, k]
            gt = seq.poses3d[frame][:, k]
            errors += list(np.linalg.norm(est[:, None] - gt[None], axis=-1).min(axis=1))
    return 1000 * float(np.nanmedian(errors))


def test_views_of_other_instants_are_moved_to_the_set_stamp():
    # Heads move fastest: shutters 27 ms apart put their views centimetres apart.
    rig = {"shutter_offsets_s": [-0.012, 0.0, 0.008, 0.015]}
    moved = fuse(**rig)
    still = fuse(motion_compensation=False, **rig)
    moved_mm = head_error_mm(*(moved[0], moved[1].result.outputs))
    still_mm = head_error_mm(*(still[0], still[1].result.outputs))
    assert moved_mm < still_mm - 0.1, (moved_mm, still_mm)
