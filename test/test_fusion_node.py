"""The fusion node as a real process on loopback DDS: 4 cameras in, 3D poses and identities out."""

from __future__ import annotations

import numpy as np
import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from ros_process import ROOT, matched_both_ways, node_diagnostics, spin_until, start, stop
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES
from muppet3d_ros.messages import stamp_to_ns
from muppet3d_ros.msg import (
    AnimalPose3D,
    AnimalPose3DArray,
    CameraCalibration,
    Detection2D,
    Detection2DArray,
    IdentityTable,
    Keypoint2D,
    RigCalibration,
)
from muppet3d_ros.nodes.qos import latched_qos
from muppet3d_ros.nodes.topics import ns_to_stamp

CALIBRATION = ROOT / "config" / "calibration_example.yaml"
CAMS = ["cam0", "cam1", "cam2", "cam3"]
TRACK_IDS = {"cam0": 10, "cam1": 11, "cam2": 12, "cam3": 13}
FRAME_NS = 33_333_333
T0_NS = 50 * 1_000_000_000
MS = 1_000_000
# A pigeon-sized pose (m) in canonical keypoint order, standing at the arena centre.
BODY = np.array(
    [
        [0.15, 0.0, 0.25],
        [0.12, 0.0, 0.27],
        [0.11, 0.02, 0.27],
        [0.11, -0.02, 0.27],
        [0.03, 0.05, 0.18],
        [0.03, -0.05, 0.18],
        [0.05, 0.0, 0.20],
        [0.02, 0.0, 0.10],
        [-0.15, 0.0, 0.12],
    ]
)


def pose_at(k: int) -> np.ndarray:
    return BODY + np.array([0.1, 0.0, 0.0]) * k * FRAME_NS * 1e-9  # 0.1 m/s along x


def tracks_message(rig, cam: str, k: int, stamp_ns: int) -> Detection2DArray:
    camera = rig[cam]
    uv = camera.project(pose_at(k))
    msg = Detection2DArray(camera_name=cam, image_width=camera.width, image_height=camera.height)
    msg.header.stamp = ns_to_stamp(stamp_ns)
    msg.header.frame_id = camera.frame_id
    msg.keypoint_names = list(KEYPOINT_NAMES)
    lo, hi = uv.min(axis=0) - 10, uv.max(axis=0) + 10
    msg.detections = [
        Detection2D(
            x1=float(lo[0]),
            y1=float(lo[1]),
            x2=float(hi[0]),
            y2=float(hi[1]),
            score=1.0,
            keypoints=[Keypoint2D(x=float(u), y=float(v), confidence=1.0) for u, v in uv],
            track_id=TRACK_IDS[cam],
            track_confirmed=True,
        )
    ]
    return msg


def fusion_diag(msg: DiagnosticArray) -> dict[str, str]:
    return {
        kv.key: kv.value
        for st in msg.status
        if st.name.partition(": ")[0] == "/fusion_node"
        for kv in st.values
    }


def test_fusion_node_fuses_four_cameras_latches_identities_and_exits_cleanly():
    rig = load_calibration(CALIBRATION)
    rclpy.init()
    node = rclpy.create_node("fusion_node_test")
    poses: list[AnimalPose3DArray] = []
    markers: list[MarkerArray] = []
    pubs = {c: node.create_publisher(Detection2DArray, f"/{c}/tracks", 10) for c in CAMS}
    poses_sub = node.create_subscription(AnimalPose3DArray, "/muppet3d/poses", poses.append, 50)
    node.create_subscription(MarkerArray, "/muppet3d/markers", markers.append, 50)
    diagnostics: list[DiagnosticArray] = []
    node.create_subscription(DiagnosticArray, "/diagnostics", diagnostics.append, 50)
    proc = start(
        "fusion_node",
        [
            "--ros-args",
            "--params-file",
            "config/fusion.yaml",
            "-p",
            f"calibration:={CALIBRATION}",
            "-p",
            "sync.stale_timeout_s:=0.3",
        ],
    )
    fusion_values = node_diagnostics(node, "/fusion_node")
    try:
        linked = lambda: matched_both_ways(fusion_values, list(pubs.values()), [poses_sub])  # noqa: E731
        assert spin_until(node, linked, timeout=40), f"fusion node never matched: {fusion_values}"
        frame_of = {}  # stamp of every published view -> its frame
        n_full, n_total = 30, 40
        for k in range(n_total):
            t = T0_NS + k * FRAME_NS
            # camera c's clock is c ms late, so a set's stamp shows which views it took
            cams = CAMS if k < n_full else CAMS[:3]  # cam3 dies
            for c, cam in enumerate(cams):
                pubs[cam].publish(tracks_message(rig, cam, k, t + c * MS))
                frame_of[t + c * MS] = k
            spin_until(node, lambda: False, timeout=0.03)
        assert spin_until(
            node,
            lambda: any(
                stamp_to_ns(p.header.stamp) >= T0_NS + (n_total - 1) * FRAME_NS for p in poses
            ),
            timeout=30,
        )

        # a subscriber that comes late still gets the identity table
        tables: list[IdentityTable] = []
        node.create_subscription(
            IdentityTable, "/muppet3d/identities", tables.append, latched_qos()
        )
        assert spin_until(node, lambda: bool(tables), timeout=30), "identity table not latched"
        first_table = tables[-1]
        # cam3 has been silent past the stale timeout: diagnostics say so (the
        # newest report: before the first frame no camera is live either)
        assert spin_until(
            node,
            lambda: bool(diagnostics) and fusion_diag(diagnostics[-1]).get("live/cam3") == "False",
            30,
        )
        values = fusion_diag(diagnostics[-1])

        # the bag loops: stamps jump back to the start
        before = len(poses)
        for k in range(10):
            for cam in CAMS:
                pubs[cam].publish(tracks_message(rig, cam, k, T0_NS + k * FRAME_NS))
            spin_until(node, lambda: False, timeout=0.03)
        assert spin_until(node, lambda: any(p.animals for p in poses[before:]), timeout=30)
    finally:
        code, out = stop(proc)
        node.destroy_node()
        rclpy.try_shutdown()
    assert code == 0, out

    looped, poses = poses[before:], poses[:before]
    stamps = [stamp_to_ns(p.header.stamp) for p in poses]
    assert stamps == sorted(stamps)
    assert set(stamps) <= set(frame_of), "pose stamps must be source image stamps"
    for p in poses:  # the frame-set stamp is the lower median of its views' stamps
        k = frame_of[stamp_to_ns(p.header.stamp)]
        view_stamps = sorted(T0_NS + k * FRAME_NS + CAMS.index(c) * MS for c in p.cameras)
        assert stamp_to_ns(p.header.stamp) == view_stamps[(len(view_stamps) - 1) // 2]
    assert len(poses) >= n_total - 10  # a few may be lost to discovery
    assert all(
        p.header.frame_id == "world" and list(p.keypoint_names) == list(KEYPOINT_NAMES)
        for p in poses
    )
    full = [p for p in poses if frame_of[stamp_to_ns(p.header.stamp)] < n_full]
    # all four views, but for a first frame or two lost to discovery
    assert sum(p.cameras == CAMS for p in full) >= n_full - 5
    degraded = [p for p in poses if frame_of[stamp_to_ns(p.header.stamp)] >= n_full]
    assert degraded and all(p.cameras == CAMS[:3] for p in degraded)

    last = poses[-1]
    assert len(last.animals) == 1
    animal = last.animals[0]
    assert animal.state == AnimalPose3D.STATE_CONFIRMED
    k = frame_of[stamp_to_ns(last.header.stamp)]
    got = np.array([(p.x, p.y, p.z) for p in animal.keypoints])
    np.testing.assert_allclose(got, pose_at(k), atol=0.01)
    assert list(animal.num_views) == [3] * 9

    table = first_table
    assert table.camera_names == CAMS and len(table.identities) == 1
    binding = table.identities[0]
    assert binding.global_id == animal.id
    assert list(binding.track_ids) == [TRACK_IDS[c] for c in CAMS]
    assert any("new id" in e or "bound" in e for e in table.events)

    assert markers and markers[-1].markers[0].action == 3  # DELETEALL
    assert "no message from camera cam3 yet" in out

    # diagnostics: staleness per camera, sync counters, state per identity
    assert float(values["staleness_s/cam3"]) > 0.3 and values["live/cam3"] == "False"
    assert int(values["sync/emitted_partial"]) >= 1 and "sync/dropped_late" in values
    assert any(k.startswith("identity/") and v == "confirmed" for k, v in values.items())

    # after the loop: a fresh identity (ids are never reused), the table says so
    assert "synchroniser and fusion reset" in out
    new_ids = {a.id for p in looped for a in p.animals}
    assert new_ids and animal.id not in new_ids
    assert [b.global_id for b in tables[-1].identities] == sorted(new_ids)


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["-p", "calibration:=/nonexistent/rig.yaml"], "does not exist"),
        (["-p", f"calibration:={CALIBRATION}", "-p", "cameras:=[cam0, cam9]"], "['cam9']"),
    ],
)
def test_bad_start_up_exits_2_with_a_message(args, message):
    proc = start("fusion_node", ["--ros-args", "--params-file", "config/fusion.yaml", *args])
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 2, out
    assert message in out


def rig_message(rig) -> RigCalibration:
    msg = RigCalibration(header=Header(frame_id=rig.world_frame))
    msg.cameras = [
        CameraCalibration(
            name=c.name,
            frame_id=c.frame_id,
            width=c.width,
            height=c.height,
            k=c.K.ravel().tolist(),
            d=c.dist[:5].tolist(),
            r=c.R.ravel().tolist(),
            t=c.t.tolist(),
        )
        for c in rig
    ]
    return msg


def test_calibration_from_the_latched_topic():
    rig = load_calibration(CALIBRATION)
    rclpy.init()
    node = rclpy.create_node("fusion_node_calib_test")
    poses: list[AnimalPose3DArray] = []
    pubs = {c: node.create_publisher(Detection2DArray, f"/{c}/tracks", 10) for c in CAMS}
    poses_sub = node.create_subscription(AnimalPose3DArray, "/muppet3d/poses", poses.append, 50)
    proc = start("fusion_node", ["--ros-args", "--params-file", "config/fusion.yaml"])
    fusion_values = node_diagnostics(node, "/fusion_node")
    try:
        linked = lambda: matched_both_ways(fusion_values, list(pubs.values()), [poses_sub])  # noqa: E731
        assert spin_until(node, linked, timeout=40), f"fusion node never matched: {fusion_values}"
        # Before the calibration: dropped, and said so. Sent a few times, so that a
        # first message lost to discovery still leaves one for the warning.
        for _ in range(3):
            for cam in CAMS:
                pubs[cam].publish(tracks_message(rig, cam, 0, T0_NS))
            spin_until(node, lambda: False, timeout=0.1)
        calib_pub = node.create_publisher(RigCalibration, "/muppet3d/calibration", latched_qos())
        calib_pub.publish(rig_message(rig))
        for k in range(1, 12):
            for cam in CAMS:
                pubs[cam].publish(tracks_message(rig, cam, k, T0_NS + k * FRAME_NS))
            spin_until(node, lambda: False, timeout=0.05)
        assert spin_until(node, lambda: any(p.animals for p in poses), timeout=5)
        first = poses[-1]
        # The same calibration again (a bag replayed anew) changes nothing.
        calib_pub.publish(rig_message(rig))
        spin_until(node, lambda: False, timeout=0.3)
        # Another recording's rig: cam0 moved 5 cm. The fusion takes it and restarts
        # its identities; the bird gets a new id, placed through the new cameras.
        moved = load_calibration(CALIBRATION)
        moved["cam0"].t = moved["cam0"].t + np.array([0.05, 0.0, 0.0])
        n_before = len(poses)
        calib_pub.publish(rig_message(moved))
        spin_until(node, lambda: False, timeout=0.3)
        for k in range(12, 24):
            for cam in CAMS:
                pubs[cam].publish(tracks_message(moved, cam, k, T0_NS + k * FRAME_NS))
            spin_until(node, lambda: False, timeout=0.05)
        assert spin_until(node, lambda: any(p.animals for p in poses[n_before + 1 :]), timeout=5)
    finally:
        code, out = stop(proc)
        node.destroy_node()
        rclpy.try_shutdown()
    assert code == 0, out
    assert "waiting for the rig calibration" in out
    assert "no rig calibration yet" in out
    assert "rig calibration from topic /muppet3d/calibration" in out
    assert out.count("new rig calibration from topic /muppet3d/calibration") == 1, out
    np.testing.assert_allclose(
        [(p.x, p.y, p.z) for p in first.animals[0].keypoints], pose_at(11), atol=0.01
    )
    last = poses[-1].animals[0]
    assert last.id > first.animals[0].id
    np.testing.assert_allclose([(p.x, p.y, p.z) for p in last.keypoints], pose_at(23), atol=0.01)
