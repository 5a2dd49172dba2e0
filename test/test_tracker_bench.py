"""The tracker benchmark measures the steady state it claims: every target matched every frame."""

from __future__ import annotations

import numpy as np

from muppet3d_ros.bench.tracker import scene
from muppet3d_ros.core.sort import Sort


def test_bench_scene_is_tracked_without_births_after_the_first_frame() -> None:
    sort = Sort()
    frames = scene(100, 40)
    for det in frames:
        out = sort.update(det)
        assert sorted(out.track_ids.tolist()) == list(range(1, 101))
    assert sort.num_tracks == 100
    np.testing.assert_array_equal(out.boxes, frames[-1].boxes)
