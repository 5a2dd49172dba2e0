"""`muppet3d export`: fused 3D poses out as a CSV table and as NWB (ndx-pose), read back."""

from __future__ import annotations

from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from pynwb import NWBHDF5IO

from muppet3d_ros.bag.messages import MessageBuilder
from muppet3d_ros.bag.writer import BagWriter
from muppet3d_ros.cli import main
from muppet3d_ros.core.keypoints import load_skeleton
from muppet3d_ros.eval.report import write_tracks3d_csv
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.poses import STATE_UNKNOWN, load_poses
from muppet3d_ros.io.poses_csv import read_poses_csv, write_poses_csv
from muppet3d_ros.io.poses_nwb import write_poses_nwb
from muppet3d_ros.messages import AnimalPoses, animal_pose_msgs
from muppet3d_ros.sim.export import GT_POSES_TOPIC, export
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory):
    seq = generate(Scenario(n_animals=3, duration_s=0.5, seed=8, entries=[(3, 0.2, np.inf)]))
    out = tmp_path_factory.mktemp("sim")
    export(seq, out, images=False)
    return out / "bag", seq


def _mouse_poses_bag(path: Path, frames: int = 4) -> tuple[np.ndarray, list[int]]:
    """A bag of AnimalPose3DArray of two mice, keypoints named in a shuffled order.

    Returns the keypoints ``(frames, 2, 15, 3)`` in the mouse skeleton's order
    (NaN: one missing point) and the stamps.
    """
    skeleton = load_skeleton("mouse")
    order = np.random.default_rng(5).permutation(skeleton.num_keypoints)
    kp = np.random.default_rng(6).normal(0, 0.05, (frames, 2, skeleton.num_keypoints, 3))
    kp[1, 0, 4] = np.nan
    stamps = [1_700_000_000_123_456_789 + f * 33_333_333 for f in range(frames)]
    b = MessageBuilder()
    k = skeleton.num_keypoints
    with BagWriter(path, b.ts) as bag:
        bag.add_topic("/muppet3d/poses", "muppet3d_ros/msg/AnimalPose3DArray")
        for f, stamp in enumerate(stamps):
            poses = AnimalPoses(
                ids=np.array([7, 8]),
                state=np.array([1, 2], np.uint8),
                keypoints=kp[f][:, order],
                confidence=np.where(np.isnan(kp[f][:, order, 0]), 0, 0.8),
                num_views=np.full((2, k), 3),
                reproj_error=np.ones(2),
                velocity=np.full((2, k, 3), np.nan),
                position_std=np.full((2, k), np.nan),
                age_s=np.zeros(2),
            )
            animals = animal_pose_msgs(poses, b.pose_types)
            msg = b.T["muppet3d_ros/msg/AnimalPose3DArray"](
                header=b.header(stamp, "world"),
                keypoint_names=[skeleton.keypoints[i] for i in order],
                cameras=["back", "mid"],
                animals=animals,
                frame_sets_shed=0,
            )
            bag.write("/muppet3d/poses", stamp, msg)
    return kp, stamps


def test_csv_round_trip_of_simulated_poses(sim_bag, tmp_path: Path) -> None:
    bag, seq = sim_bag
    rows, skeleton = load_poses(bag, topic=GT_POSES_TOPIC)
    assert skeleton.name == "pigeon"
    assert len(rows) == int(seq.present.sum())  # bird 3 enters late: fewer rows before
    write_poses_csv(rows, tmp_path / "poses.csv")
    header = (tmp_path / "poses.csv").read_text().splitlines()[0].split(",")
    assert header[:7] == [
        "stamp",
        "id",
        "state",
        "hd_beak_x",
        "hd_beak_y",
        "hd_beak_z",
        "hd_beak_conf",
    ]
    assert len(header) == 3 + 4 * 9
    back = read_poses_csv(tmp_path / "poses.csv")
    assert back.keypoint_names == skeleton.keypoints
    np.testing.assert_array_equal(back.stamps_ns, rows.stamps_ns)  # to the nanosecond
    np.testing.assert_array_equal(back.ids, rows.ids)
    np.testing.assert_array_equal(back.state, rows.state)
    np.testing.assert_allclose(back.keypoints, rows.keypoints, rtol=1e-8, atol=1e-12)
    np.testing.assert_allclose(back.confidence, rows.confidence)
    # Against the simulation itself: row (frame t, bird a) holds the bird's pose at t.
    t = np.searchsorted(seq.stamps_ns, back.stamps_ns)
    a = np.searchsorted(seq.ids, back.ids)
    np.testing.assert_allclose(back.keypoints, seq.poses3d[t, a], atol=1e-8)


def test_missing_points_stay_missing_in_csv_and_nwb(tmp_path: Path) -> None:
    kp, stamps = _mouse_poses_bag(tmp_path / "bag")
    rows, skeleton = load_poses(tmp_path / "bag")
    assert skeleton.name == "mouse"  # found by the names the messages carry
    np.testing.assert_allclose(rows.keypoints.reshape(kp.shape), kp, equal_nan=True)
    assert rows.state.tolist() == [1, 2] * len(stamps)
    write_poses_csv(rows, tmp_path / "poses.csv")
    table = pd.read_csv(tmp_path / "poses.csv")
    assert np.isnan(table.loc[2, "TailTip_x"]) and table.loc[2, "TailTip_conf"] == 0
    assert ",," in (tmp_path / "poses.csv").read_text().splitlines()[3]  # an empty cell
    write_poses_nwb(rows, skeleton, tmp_path / "poses.nwb")
    with NWBHDF5IO(str(tmp_path / "poses.nwb"), "r") as io:
        series = io.read().processing["behavior"]["animal_7"].pose_estimation_series["TailTip"]
        assert np.isnan(series.data[1]).all() and series.confidence[1] == 0


def test_nwb_round_trip_with_pynwb(sim_bag, tmp_path: Path) -> None:
    bag, _ = sim_bag
    assert (
        main(["export", str(bag), "--topic", GT_POSES_TOPIC, "--nwb", str(tmp_path / "p.nwb")]) == 0
    )
    rows, skeleton = load_poses(bag, topic=GT_POSES_TOPIC)
    with NWBHDF5IO(str(tmp_path / "p.nwb"), "r") as io:
        nwb = io.read()
        module = nwb.processing["behavior"]
        nwb_skeleton = module["Skeletons"].skeletons[skeleton.name]
        assert list(nwb_skeleton.nodes[:]) == list(skeleton.keypoints)
        assert nwb_skeleton.edges[:].tolist() == [list(e) for e in skeleton.edges]
        start_ns = int(nwb.session_start_time.timestamp()) * 1_000_000_000
        assert nwb.session_start_time.tzinfo is not None
        animals = sorted(n for n in module.data_interfaces if n.startswith("animal_"))
        assert animals == [f"animal_{i}" for i in sorted(set(rows.ids.tolist()))]
        for animal in set(rows.ids.tolist()):
            estimation = module[f"animal_{animal}"]
            assert estimation.skeleton.name == skeleton.name
            assert sorted(estimation.pose_estimation_series) == sorted(skeleton.keypoints)
            mine = rows.ids == animal
            for k, name in enumerate(skeleton.keypoints):
                series = estimation.pose_estimation_series[name]
                assert series.unit == "m"
                np.testing.assert_array_equal(series.data[:], rows.keypoints[mine, k])
                np.testing.assert_array_equal(series.confidence[:], rows.confidence[mine, k])
                stamps = start_ns + np.round(series.timestamps[:] * 1e9).astype(np.int64)
                np.testing.assert_array_equal(stamps, rows.stamps_ns[mine])
    assert datetime.fromtimestamp(start_ns / 1e9, UTC) <= datetime.fromtimestamp(
        rows.stamps_ns.min() / 1e9, UTC
    )


def test_export_of_the_offline_pipelines_tracks3d_csv(tmp_path: Path, capsys) -> None:
    skeleton = load_skeleton("mouse")
    kp = np.random.default_rng(2).normal(0, 0.05, (3, 2, skeleton.num_keypoints, 3))
    ids = np.array([[4, 9], [4, -1], [4, 9]])
    conf = np.full(kp.shape[:3], 0.7)
    views = np.full(kp.shape[:3], 2)
    stamps = np.array([10, 20, 30]) * 1_000_000
    write_tracks3d_csv(
        tmp_path / "tracks3d.csv", np.arange(3), stamps, ids, kp, conf, views, skeleton.keypoints
    )
    assert main(["export", str(tmp_path), "--csv", str(tmp_path / "out.csv")]) == 0
    assert "5 poses of 2 animals in 3 frames, skeleton 'mouse'" in capsys.readouterr().out
    back = read_poses_csv(tmp_path / "out.csv")
    assert back.ids.tolist() == [4, 9, 4, 4, 9]
    assert np.all(back.state == STATE_UNKNOWN)  # tracks3d.csv does not record it: empty cells
    assert pd.read_csv(tmp_path / "out.csv")["state"].isna().all()
    np.testing.assert_allclose(back.keypoints[1], kp[0, 1], atol=5e-7)  # tracks3d.csv: to 1 µm


def test_export_errors_say_what_to_do(sim_bag, tmp_path: Path, capsys) -> None:
    bag, _ = sim_bag
    assert main(["export", str(bag), "--csv", str(tmp_path / "x.csv")]) == 2
    assert "has no /muppet3d/poses topic" in capsys.readouterr().err
    assert main(["export", str(bag), "--topic", GT_POSES_TOPIC]) == 2
    assert "give --csv OUT.csv and/or --nwb OUT.nwb" in capsys.readouterr().err
    with pytest.raises(InputError, match="is not a permutation of skeleton 'mouse'"):
        load_poses(bag, skeleton="mouse", topic=GT_POSES_TOPIC)
