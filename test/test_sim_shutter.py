"""Simulated rigs without a common trigger: shutters apart, stamps jittering."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages

from muppet3d_ros.sim.render import Renderer
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate

MS = 1_000_000
OFFSETS = [-0.006, 0.0, 0.004, 0.009]


@pytest.fixture(scope="module")
def rigs():
    """The same scene with synchronised and with free-running shutters."""
    sc = dict(n_animals=3, duration_s=1.0, seed=5, width=320, height=180)
    return generate(Scenario(**sc)), generate(
        Scenario(**sc, shutter_offsets_s=OFFSETS, stamp_jitter_s=0.0015)
    )


def test_each_view_shows_the_birds_at_its_own_shutter_instant(rigs):
    sync, free = rigs
    # The 3D ground truth stays on the nominal instants; so does a camera at offset 0.
    assert np.array_equal(free.stamps_ns, sync.stamps_ns)
    assert np.array_equal(free.poses3d, sync.poses3d, equal_nan=True)
    assert np.array_equal(free.keypoints2d[:, 1], sync.keypoints2d[:, 1], equal_nan=True)
    assert np.array_equal(free.visibility[:, 1], sync.visibility[:, 1])
    for c, offset in enumerate(OFFSETS):
        if offset == 0:
            continue
        # Between the nominal frames, where the shutter falls (30 fps).
        w = offset * 30
        k = sync.keypoints2d[:, c]
        at_shutter = k[:-1] + w * (k[1:] - k[:-1]) if w > 0 else k[1:] + w * (k[1:] - k[:-1])
        seen = free.keypoints2d[:-1, c] if w > 0 else free.keypoints2d[1:, c]
        assert np.nanmedian(np.abs(seen - at_shutter)) < 0.01
        assert np.nanmax(np.abs(seen - at_shutter)) < 0.3
        assert np.nanmax(np.abs(seen - (k[:-1] if w > 0 else k[1:]))) > 0.2
    # A shutter before the first frame: the motion continues backwards.
    assert np.isfinite(free.keypoints2d[0, 0]).all()


def test_stamps_are_the_shutter_instants_plus_jitter(rigs):
    _, free = rigs
    offsets_ns = np.round(np.array(OFFSETS) * 1e9).astype(np.int64)
    assert np.array_equal(free.shutter_ns - free.stamps_ns[:, None], np.tile(offsets_ns, (30, 1)))
    jitter = (free.camera_stamps_ns - free.shutter_ns) / MS
    assert 1.0 < jitter.std() < 2.0 and abs(jitter.mean()) < 0.5


def test_images_are_drawn_at_the_shutter_instant(rigs):
    sync, free = rigs
    draw = Renderer(free.rig, 3, free.scenario.seed)
    assert np.array_equal(draw.render(free, 10, 1), draw.render(sync, 10, 1))
    moved = [not np.array_equal(draw.render(free, t, 3), draw.render(sync, t, 3)) for t in (5, 15)]
    assert all(moved)


def test_shutter_offsets_are_checked():
    with pytest.raises(ValueError, match="3 values for 4 cameras"):
        Scenario(shutter_offsets_s=[0.0, 0.001, 0.002])
    with pytest.raises(ValueError, match="half a frame period"):
        Scenario(fps=30.0, shutter_offsets_s=[0.0, 0.0, 0.0, 0.02])


def test_sim_command_writes_a_free_running_rig(tmp_path, capsys):
    from muppet3d_ros.cli import main

    out = tmp_path / "free"
    rc = main(
        ["sim", "--out", str(out), "--animals", "2", "--duration", "0.3", "--no-images",
         "--detections", "--shutter-offsets", "-6,0,4,9", "--stamp-jitter", "1.5"]
    )  # fmt: skip
    assert rc == 0
    gt = np.load(out / "ground_truth.npz")
    assert np.array_equal(gt["shutter_ns"][0] - gt["stamps_ns"][0], [-6 * MS, 0, 4 * MS, 9 * MS])
    stamps = defaultdict(list)
    topics = [*(f"/cam{c}/detections" for c in range(4)), "/ground_truth/poses"]
    for m in read_ros2_messages(str(next((out / "bag").glob("*.mcap"))), topics=topics):
        stamps[m.channel.topic].append(
            m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec
        )
    for c in range(4):
        assert stamps[f"/cam{c}/detections"] == gt["camera_stamps_ns"][:, c].tolist()
    assert stamps["/ground_truth/poses"] == gt["stamps_ns"].tolist()
    with pytest.raises(SystemExit):
        main(["sim", "--out", str(tmp_path / "bad"), "--shutter-offsets", "-6,zero"])
