"""Simulator exports: calibration round trip, bag (two decoders), MOT files, 3D-POP, bytes."""

from __future__ import annotations

import hashlib
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest
from mcap_ros2.reader import read_ros2_messages
from rosbags.rosbag2 import Reader

from muppet3d_ros.bag.qos import is_latched
from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.keypoints import BOTTOM_KEEL, KEYPOINT_NAMES
from muppet3d_ros.sim.export import export, export_pop3d
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate

SCENARIO = Scenario(
    n_animals=3, duration_s=0.5, width=320, height=180, seed=4, dropouts=[("cam2", 0.2, 0.3)]
)


@pytest.fixture(scope="module")
def exported(tmp_path_factory):
    seq = generate(SCENARIO)
    out = tmp_path_factory.mktemp("sim") / "a"
    counts = export(seq, out, detections=True)
    return seq, out, counts


def _digest(root: Path) -> dict[str, str]:
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file()
    }


def test_calibration_round_trip_reprojects_ground_truth(exported):
    seq, out, _ = exported
    for name in ("calibration.yaml", "calibration.toml"):
        rig = load_calibration(out / name)
        assert rig.names == seq.rig.names
        for c, cam in enumerate(rig):
            assert cam.frame_id == seq.rig[c].frame_id
            err = np.abs(cam.project(seq.poses3d) - seq.keypoints2d[:, c])
            assert np.nanmax(err) < 1e-6, (name, cam.name)
            assert np.array_equal(np.isnan(err), np.isnan(seq.keypoints2d[:, c]))


def test_bag_decodes_with_mcap_ros2_and_rosbags(exported):
    seq, out, counts = exported
    mcap = next((out / "bag").glob("*.mcap"))
    by_topic = defaultdict(list)
    for m in read_ros2_messages(str(mcap)):
        by_topic[m.channel.topic].append(m)
    T = seq.n_frames
    active = seq.camera_active.sum(0)
    expected = {"/tf_static": 1, "/muppet3d/calibration": 1, "/ground_truth/poses": T}
    for c, cam in enumerate(seq.rig.names):
        expected |= {
            f"/{cam}/camera_info": 1,
            f"/{cam}/image_raw/compressed": active[c],
            f"/{cam}/ground_truth/detections": active[c],
            f"/{cam}/detections": active[c],
        }
    assert {k: len(v) for k, v in by_topic.items()} == expected == counts
    # The dropout silences cam2 for frames 6..8 (t in [0.2, 0.3)).
    assert active[2] == T - 3
    # Stamps: every camera's messages of a frame carry the frame's stamp and optical frame.
    stamps = set(seq.stamps_ns.tolist())
    for c, cam in enumerate(seq.rig.names):
        for topic in ("image_raw/compressed", "ground_truth/detections", "detections"):
            msgs = by_topic[f"/{cam}/{topic}"]
            st = [m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec for m in msgs]
            assert st == seq.stamps_ns[seq.camera_active[:, c]].tolist()
            assert all(m.log_time_ns == s for m, s in zip(msgs, st, strict=True))
            assert {m.ros_msg.header.frame_id for m in msgs} == {f"{cam}_optical_frame"}
    assert set(stamps) == {
        m.ros_msg.header.stamp.sec * 10**9 + m.ros_msg.header.stamp.nanosec
        for m in by_topic["/ground_truth/poses"]
    }
    # Ground-truth detections carry the animal ids, keypoints and visibility.
    gt0 = by_topic["/cam0/ground_truth/detections"][0].ros_msg
    assert list(gt0.keypoint_names) == list(KEYPOINT_NAMES)
    ref = seq.gt_detections(0, 0)
    assert [d.track_id for d in gt0.detections] == ref.track_ids.tolist()
    xyc = np.array([[[k.x, k.y, k.confidence] for k in d.keypoints] for d in gt0.detections])
    assert np.allclose(xyc, ref.keypoints, equal_nan=True, atol=1e-4)
    poses = by_topic["/ground_truth/poses"][0].ros_msg
    assert [a.id for a in poses.animals] == [1, 2, 3]
    p = np.array([[[k.x, k.y, k.z] for k in a.keypoints] for a in poses.animals])
    assert np.allclose(p, seq.poses3d[0])
    jpeg = bytes(by_topic["/cam0/image_raw/compressed"][0].ros_msg.data)
    assert jpeg[:2] == b"\xff\xd8"
    # rosbags reads the same bag through metadata.yaml, with latched QoS on the static topics.
    ts = make_typestore()
    with Reader(out / "bag") as reader:
        conns = {c.topic: c for c in reader.connections}
        assert set(conns) == set(expected)
        assert is_latched(conns["/muppet3d/calibration"].ext.offered_qos_profiles)
        assert not is_latched(conns["/cam0/image_raw/compressed"].ext.offered_qos_profiles)
        for conn, _, raw in reader.messages([conns["/muppet3d/calibration"], conns["/tf_static"]]):
            msg = ts.deserialize_cdr(raw, conn.msgtype)
            if conn.topic == "/tf_static":
                tf = msg.transforms[0]
                assert tf.child_frame_id == "cam0_optical_frame"
                assert np.allclose(
                    [
                        tf.transform.translation.x,
                        tf.transform.translation.y,
                        tf.transform.translation.z,
                    ],
                    seq.rig[0].center,
                )
            else:
                assert [c.name for c in msg.cameras] == seq.rig.names
                assert np.allclose(msg.cameras[1].t, seq.rig[1].t)


def test_mot_ground_truth_files(exported):
    seq, out, _ = exported
    rows = np.loadtxt(out / "gt" / "cam1" / "gt.txt", delimiter=",")
    assert rows.shape == (np.isfinite(seq.boxes[:, 1, :, 0]).sum(), 9)
    first = rows[rows[:, 0] == 1]
    b = seq.boxes[0, 1, first[:, 1].astype(int) - 1]
    assert np.allclose(first[:, 2:6], np.c_[b[:, :2], b[:, 2:] - b[:, :2]], atol=1e-5)
    # No rows while cam2 is dropped.
    frames2 = set(np.loadtxt(out / "gt" / "cam2" / "gt.txt", delimiter=",")[:, 0].astype(int))
    assert frames2.isdisjoint({7, 8, 9})
    assert "seqLength=15" in (out / "gt" / "cam0" / "seqinfo.ini").read_text()
    r3 = np.loadtxt(out / "gt" / "3d" / "gt.txt", delimiter=",")
    assert r3.shape == (15 * 3, 5)
    assert np.allclose(r3[:3, 2:], seq.poses3d[0, :, BOTTOM_KEEL], atol=1e-6)
    gt = np.load(out / "ground_truth.npz")
    assert np.array_equal(gt["visibility"], seq.visibility)


def test_same_seed_same_bytes(exported, tmp_path):
    _, out, _ = exported
    export(generate(SCENARIO), tmp_path / "b", detections=True)
    assert _digest(out) == _digest(tmp_path / "b")


def test_pop3d_layout_reads_back(tmp_path):
    from muppet3d_ros.eval.pop3d import load_sequence

    seq = generate(Scenario(n_animals=2, duration_s=0.2, width=3840, height=2160, seed=2))
    seq_dir = export_pop3d(seq, tmp_path)
    assert (tmp_path / "Pop3DMetadata.csv").is_file()
    pop = load_sequence(seq_dir)
    assert pop.subjects == ["B1", "B2"]
    assert np.allclose(pop.keypoints3d, seq.poses3d, atol=1e-6)
    in_view = (seq.visibility != 0)[..., None]
    assert np.allclose(
        pop.keypoints2d,
        np.where(in_view, seq.keypoints2d, np.nan).transpose(1, 0, 2, 3, 4),
        atol=1e-3,
        equal_nan=True,
    )
    rig = load_calibration(seq_dir)
    assert np.allclose(rig.project(seq.poses3d), seq.rig.project(seq.poses3d), atol=1e-6)


def test_contact_sheet_draws_every_view(exported):
    from muppet3d_ros.tools.contact_sheet import contact_sheet

    seq, out, _ = exported
    sheet = contact_sheet(out, frame=0)
    assert sheet.shape == (2 * 180, 2 * 320, 3)
    # Annotations are drawn: the sheet differs from the bare render where the birds are.
    from muppet3d_ros.sim.render import Renderer

    bare = Renderer(seq.rig, len(seq.ids), seq.scenario.seed).render(seq, 0, 0)
    assert np.abs(sheet[:180, :320].astype(int) - bare).max() > 100
    # Frame 7 falls in cam2's dropout: its tile is black apart from the label.
    dropped = contact_sheet(out, frame=7)[180:, :320]
    assert (dropped[40:] == 0).all()


def test_sim_command(tmp_path, capsys):
    from muppet3d_ros.cli import main

    rc = main(
        ["sim", "--out", str(tmp_path / "s"), "--animals", "2", "--duration", "0.2",
         "--cameras", "2", "--no-images", "--enter", "2:0.1:inf", "--dropout", "cam1:0:0.1"]
    )  # fmt: skip
    assert rc == 0
    assert "simulated 6 frames x 2 cameras x 2 animals" in capsys.readouterr().out
    gt = np.load(tmp_path / "s" / "ground_truth.npz")
    assert gt["present"][:, 1].tolist() == [False, False, False, True, True, True]
    assert gt["camera_active"][:, 1].tolist() == [False, False, False, True, True, True]
    assert main(["sim", "--out", str(tmp_path / "t"), "--animals", "2", "--dropout", "cam7:0:1",
                 "--no-bag"]) == 2  # fmt: skip
    with pytest.raises(SystemExit):
        main(["sim", "--out", str(tmp_path / "u"), "--enter", "two:0:1"])


def test_raw_images_and_stamp_jitter(tmp_path):
    from muppet3d_ros.sim.export import write_bag
    from muppet3d_ros.sim.render import Renderer

    seq = generate(Scenario(n_animals=2, duration_s=0.1, n_cameras=2, width=160, height=90,
                            stamp_jitter_s=0.003, seed=9))  # fmt: skip
    write_bag(seq, tmp_path / "bag", raw_images=True)
    msgs = defaultdict(list)
    for m in read_ros2_messages(str(next((tmp_path / "bag").glob("*.mcap")))):
        msgs[m.channel.topic].append(m.ros_msg)
    assert "/cam0/image_raw/compressed" not in msgs
    img = msgs["/cam1/image_raw"][2]
    assert (img.encoding, img.width, img.height, img.step) == ("bgr8", 160, 90, 480)
    expected = Renderer(seq.rig, 2, seq.scenario.seed).render(seq, 2, 1)
    assert np.array_equal(np.frombuffer(bytes(img.data), np.uint8).reshape(90, 160, 3), expected)
    for c in range(2):
        for topic in ("image_raw", "ground_truth/detections"):
            st = [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                  for m in msgs[f"/cam{c}/{topic}"]]  # fmt: skip
            assert st == seq.camera_stamps_ns[:, c].tolist()
    assert not np.array_equal(seq.camera_stamps_ns[:, 0], seq.camera_stamps_ns[:, 1])
