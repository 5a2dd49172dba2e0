"""The offline pipeline chains tracking, synchronisation and fusion as the node graph does."""

from __future__ import annotations

import numpy as np
import pytest

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import BOTTOM_KEEL
from muppet3d_ros.offline.pipeline import Pipeline, as_transmitted
from muppet3d_ros.sim.noise import noisy_sequence
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


@pytest.fixture(scope="module")
def five_birds():
    seq = generate(Scenario(n_animals=5, duration_s=3.0, seed=3))
    return seq, noisy_sequence(seq)


def run(seq, frames) -> Pipeline:
    pipeline = Pipeline(seq.rig, seq.rig.names)
    for views in frames:
        for det in views:
            pipeline.push(det)
    pipeline.finish()
    return pipeline


def test_every_frame_is_fused_and_each_bird_gets_one_identity(five_birds) -> None:
    seq, frames = five_birds
    result = run(seq, frames).result
    assert len(result.outputs) == seq.n_frames
    stamps = [o.stamp_ns for o in result.outputs]
    assert stamps == sorted(stamps) and stamps[-1] == int(seq.camera_stamps_ns[-1].min())
    last = result.outputs[-1]
    confirmed = last.ids[last.state == 1]
    assert len(confirmed) == 5, last.ids
    # Each confirmed identity sits on one bird: bottom keel within 30 mm of its ground truth.
    gt = seq.poses3d[-1][:, BOTTOM_KEEL]
    est = last.keypoints[last.state == 1][:, BOTTOM_KEEL]
    d = np.linalg.norm(est[:, None] - gt[None], axis=-1)
    assert (d.min(axis=1) < 0.03).all(), d.min(axis=1)
    assert len(set(d.argmin(axis=1))) == 5
    assert all(len(result.tracks[c]) == seq.n_frames for c in seq.rig.names)


def test_same_input_same_output(five_birds) -> None:
    seq, frames = five_birds
    a, b = run(seq, frames[:30]).result, run(seq, frames[:30]).result
    for x, y in zip(a.outputs, b.outputs, strict=True):
        np.testing.assert_array_equal(x.ids, y.ids)
        np.testing.assert_array_equal(x.keypoints, y.keypoints)


def test_detections_are_rounded_as_messages_carry_them() -> None:
    det = Detections([[0.1, 0.2, 10.3, 20.7]], [1 / 3], np.full((1, 9, 3), 1 / 7), camera="cam0")
    out = as_transmitted(det)
    assert out.keypoints[0, 0, 0] == np.float32(1 / 7) and out.camera == "cam0"


def test_unknown_camera_is_counted_not_fatal(five_birds) -> None:
    seq, _ = five_birds
    pipeline = Pipeline(seq.rig, seq.rig.names)
    assert pipeline.push(Detections.empty(camera="cam9", stamp_ns=1)) == []
    assert pipeline.result.counters["dropped/unknown_camera"] == 1
