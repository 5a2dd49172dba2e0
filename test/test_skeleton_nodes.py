"""The nodes for a skeleton other than the pigeon: sleap-anipose's mouse on its 4 cameras.

Nodes take ``-p skeleton:=mouse``; tracks arrive in any order of the mouse's
names and are fused in the skeleton's; a camera publishing another skeleton's
names is rejected, counted and shown as an ERROR status, never fused; the
session's side camera, calibrated with the top camera's extrinsics, is named in
a WARN status.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Point, Pose, PoseStamped
from realdata_bags import MOUSE, MOUSE_CAMERAS, mouse_views
from ros_process import STARTUP_S, node_diagnostics, spin_until, start, stop
from std_msgs.msg import Header
from visualization_msgs.msg import MarkerArray

from muppet3d_ros.core.keypoints import PIGEON, load_skeleton
from muppet3d_ros.msg import AnimalPose3D, AnimalPose3DArray, Detection2DArray
from muppet3d_ros.nodes.convert import detections_to_msg
from muppet3d_ros.nodes.fusion_node import FusionNode
from muppet3d_ros.nodes.graph_node import GraphNode
from muppet3d_ros.nodes.lifecycle import EXIT_STARTUP_ERROR
from muppet3d_ros.nodes.pose_follower import PoseFollower
from muppet3d_ros.nodes.topics import ns_to_stamp

SKELETON = load_skeleton("mouse")
CALIBRATION = MOUSE / "calibration.toml"
CAMERAS = "cameras:=[" + ", ".join(MOUSE_CAMERAS) + "]"
SHUFFLED = tuple(reversed(SKELETON.keypoints))  # the top camera's model declares this order


def _msg(det) -> Detection2DArray:
    return detections_to_msg(det, Header(stamp=ns_to_stamp(det.stamp_ns), frame_id=det.frame_id))


def _statuses(node) -> dict[str, DiagnosticStatus]:
    """The latest status of each ``<node>: <task>`` on /diagnostics, while ``node`` spins."""
    latest: dict[str, DiagnosticStatus] = {}

    def keep(msg: DiagnosticArray) -> None:
        latest.update({s.name: s for s in msg.status})

    node.create_subscription(DiagnosticArray, "/diagnostics", keep, 50)
    return latest


def test_fusion_node_fuses_mouse_tracks_in_any_order_and_rejects_pigeon_names(in_process):
    fusion, probe, spin = in_process(
        FusionNode,
        "--params-file",
        "config/fusion.yaml",
        "-p",
        "skeleton:=mouse",
        "-p",
        f"calibration:={CALIBRATION}",
        "-p",
        CAMERAS,
        # 30 frame sets: the camera check must look at each to judge within them.
        "-p",
        "algorithm.consistency.interval:=1",
    )
    assert fusion.skeleton == SKELETON
    poses: list[AnimalPose3DArray] = []
    markers: list[MarkerArray] = []
    probe.create_subscription(AnimalPose3DArray, "/muppet3d/poses", poses.append, 100)
    probe.create_subscription(MarkerArray, "/muppet3d/markers", markers.append, 100)
    statuses = _statuses(probe)
    pubs = {c: probe.create_publisher(Detection2DArray, f"/{c}/tracks", 100) for c in MOUSE_CAMERAS}
    assert spin(lambda: all(p.get_subscription_count() for p in pubs.values()))
    _, frames = mouse_views(30)
    for frame in frames:
        for cam, det in frame.items():
            if cam == "top":  # the same keypoints in another order: reordered, not rejected
                det = det.select(slice(None))
                det.keypoints = det.keypoints[:, [SKELETON.index[n] for n in SHUFFLED]]
                det.keypoint_names = SHUFFLED
            pubs[cam].publish(_msg(det))
        spin(lambda: False, timeout=0.05)
    assert spin(lambda: len(poses) >= 28), f"{len(poses)} poses"
    assert all(list(p.keypoint_names) == list(SKELETON.keypoints) for p in poses)
    fused = [a for p in poses[-5:] for a in p.animals if a.state == AnimalPose3D.STATE_CONFIRMED]
    assert fused, "the mouse was never confirmed"
    nose = np.array([[k.x, k.y, k.z] for k in (a.keypoints[0] for a in fused)])
    assert np.isfinite(nose).all()
    # Markers: spheres a third of a pigeon's and lines along the mouse's edges.
    spheres = [m for ma in markers for m in ma.markers if m.ns == "keypoints"]
    lines = [m for ma in markers for m in ma.markers if m.ns == "skeleton"]
    assert spheres and spheres[-1].scale.x == pytest.approx(0.02 * SKELETON.scale)
    assert lines and max(len(m.points) for m in lines) <= 2 * len(SKELETON.edges)
    # The session's side camera carries the top camera's extrinsics: the fusion names it.
    cameras = "/fusion_node: cameras"
    assert spin(lambda: cameras in statuses and statuses[cameras].level == DiagnosticStatus.WARN)
    assert statuses[cameras].message.startswith("side flagged: ")

    # A camera running a pigeon model: all its detections rejected, counted, shown.
    pigeon = frames[-1]["side"].select(slice(0, 0))
    pigeon.keypoint_names = PIGEON.keypoints
    pigeon.keypoints = np.zeros((0, PIGEON.num_keypoints, 3))
    pubs["side"].publish(_msg(pigeon))
    key = "/fusion_node: keypoints"
    assert spin(lambda: key in statuses and statuses[key].level == DiagnosticStatus.ERROR)
    assert "side" in statuses[key].message and "hd_beak" in statuses[key].message
    assert fusion.diagnostics.counters["rejected/keypoint_names"] == 0  # the message had none
    bad = frames[-1]["side"]
    bad.keypoint_names = tuple(f"kp{i}" for i in range(SKELETON.num_keypoints))
    pubs["side"].publish(_msg(bad))
    assert spin(lambda: fusion.diagnostics.counters["rejected/keypoint_names"] == len(bad))


def test_fusion_node_takes_the_world_frame_from_its_parameters_and_reports_it(in_process):
    fusion, _, _ = in_process(
        FusionNode,
        "--params-file",
        "config/fusion.yaml",
        "-p",
        f"calibration:={CALIBRATION}",
        "-p",
        CAMERAS,
        "-p",
        "skeleton:=mouse",
        "-p",
        "algorithm.world.up:=[0.0, -1.0, 0.0]",
        "-p",
        "algorithm.world.floor_m:=0.05",
    )
    assert fusion.config.world.up == [0.0, -1.0, 0.0] and fusion.config.world.floor_m == 0.05
    world = fusion.fusion.world
    assert world.known and world.source == "parameters"
    np.testing.assert_allclose(world.up, [0.0, -1.0, 0.0])
    assert fusion.diagnostics.values["world"] == (
        "up [0.000, -1.000, 0.000], floor 0.0500 m (parameters)"
    )


def test_fusion_node_leaves_an_unset_world_unknown(in_process):
    # config/fusion.yaml: up [] (which a parameter file delivers as unset), floor .nan.
    fusion, _, _ = in_process(
        FusionNode, "--params-file", "config/fusion.yaml", "-p", f"calibration:={CALIBRATION}",
        "-p", CAMERAS,
    )  # fmt: skip
    assert fusion.config.world.up == [] and math.isnan(fusion.config.world.floor_m)
    assert fusion.skeleton == PIGEON  # the default


def test_fusion_node_warns_naming_a_camera_the_fusion_flags(in_process):
    fusion, probe, spin = in_process(
        FusionNode, "-p", f"calibration:={CALIBRATION}", "-p", CAMERAS, "-p", "skeleton:=mouse"
    )
    statuses = _statuses(probe)
    good = {"error_px": 1.4, "frames": 30, "flagged": False, "reason": "agrees"}
    bad = {"error_px": 95.8, "frames": 30, "flagged": True, "reason": "lands 95.8 px off"}
    fusion._report_cameras({"mid": good, "side": bad, "top": good, "back": good})
    key = "/fusion_node: cameras"
    assert spin(lambda: key in statuses and statuses[key].level == DiagnosticStatus.WARN)
    assert "side flagged: lands 95.8 px off" in statuses[key].message
    assert "mid" not in statuses[key].message
    values = node_diagnostics(probe, "/fusion_node")
    assert spin(lambda: values.get("camera_error_px/side") == "95.80")
    fusion._report_cameras({"mid": good, "side": {**bad, "flagged": False}})
    assert spin(lambda: statuses[key].level == DiagnosticStatus.OK)


def test_graph_node_gives_its_skeleton_to_every_node(in_process):
    graph, _, _ = in_process(
        GraphNode,
        "-p",
        "skeleton:=mouse",
        "-p",
        CAMERAS,
        "-p",
        f"calibration:={CALIBRATION}",
        "-p",
        "pose:=false",
        "-p",
        "follower:=true",
    )
    nodes = graph.build()[1:]
    try:
        assert {type(n).__name__ for n in nodes} == {"TrackerNode", "FusionNode", "PoseFollower"}
        assert all(n.skeleton == SKELETON for n in nodes)
    finally:
        for n in nodes:
            n.destroy_node()


def test_pose_follower_follows_a_mouse_head_by_the_names_the_poses_carry(in_process):
    follower, probe, spin = in_process(PoseFollower, "-p", "skeleton:=mouse")
    heads: list[PoseStamped] = []
    probe.create_subscription(PoseStamped, "/pose_follower/head_pose", heads.append, 10)
    assert spin(lambda: follower.pub.get_subscription_count() > 0)
    kp = {n: np.zeros(3) for n in SKELETON.keypoints}
    kp["Head"], kp["Nose"] = np.array([0.1, 0.2, 0.05]), np.array([0.12, 0.2, 0.05])
    kp["Ear_L"], kp["Ear_R"] = np.array([0.1, 0.21, 0.05]), np.array([0.1, 0.19, 0.05])
    msg = AnimalPose3DArray(keypoint_names=list(SHUFFLED))
    msg.header.stamp = follower.get_clock().now().to_msg()
    n = len(SHUFFLED)
    # The fusion's head pose, and the head keypoints' views and confidences found by name.
    head = Pose(position=Point(x=0.1, y=0.2, z=0.05))
    msg.animals = [
        AnimalPose3D(
            id=1,
            state=AnimalPose3D.STATE_CONFIRMED,
            keypoints=[Point(x=float(p[0]), y=float(p[1]), z=float(p[2])) for p in
                       (kp[n] for n in SHUFFLED)],
            confidence=[1.0] * n, num_views=[3] * n, valid=[True] * n, has_head=True, head=head,
        )
    ]  # fmt: skip
    follower.on_poses(msg)
    assert spin(lambda: heads)
    q = heads[-1].pose.orientation
    assert heads[-1].pose.position.y == pytest.approx(0.2)
    # Facing +x (Head -> Nose), level: the identity rotation.
    assert (q.x, q.y, q.z, q.w) == pytest.approx((0, 0, 0, 1), abs=1e-9)
    follower.on_poses(AnimalPose3DArray(keypoint_names=list(PIGEON.keypoints), animals=msg.animals))
    assert follower.diagnostics.counters["rejected/keypoint_names"] == 1


def test_headless_skeleton_stops_the_follower_saying_why():
    proc = start("pose_follower", ["--ros-args", "-p", "skeleton:=fly"])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == EXIT_STARTUP_ERROR, out
    assert "skeleton 'fly' defines no head" in out


def test_a_pose_model_without_the_skeletons_keypoints_stops_the_pose_node():
    proc = start("pose_node", ["--ros-args", "-p", "skeleton:=mouse", "-p", "device:=cpu"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == EXIT_STARTUP_ERROR, out
    assert "is not a permutation of skeleton 'mouse'" in out and "Nose" in out


def test_an_unknown_skeleton_stops_a_node_naming_the_choices():
    proc = start("tracker_node", ["--ros-args", "-p", "skeleton:=dragon"])
    out, _ = proc.communicate(timeout=30)
    assert proc.returncode == EXIT_STARTUP_ERROR, out
    assert "parameter skeleton" in out and "'dragon'" in out and "mouse" in out


def test_tracker_node_rejects_and_reports_another_skeletons_names(node):
    tracks: list[Detection2DArray] = []
    statuses = _statuses(node)
    values = node_diagnostics(node, "/back/tracker_node")
    pub = node.create_publisher(Detection2DArray, "/back/detections", 10)
    node.create_subscription(Detection2DArray, "/back/tracks", tracks.append, 10)
    proc = start("tracker_node", ["--ros-args", "-r", "__ns:=/back", "-p", "skeleton:=mouse"])
    try:
        assert spin_until(node, lambda: pub.get_subscription_count() > 0, timeout=STARTUP_S)
        assert spin_until(node, lambda: int(values.get("publishers/back/detections", 0)), 30)
        _, frames = mouse_views(1)
        det = frames[0]["back"]
        det.keypoint_names = tuple(f"kp{i}" for i in range(SKELETON.num_keypoints))
        pub.publish(_msg(det))
        key = "/back/tracker_node: keypoints"
        assert spin_until(
            node, lambda: key in statuses and statuses[key].level == DiagnosticStatus.ERROR, 15
        )
        assert spin_until(node, lambda: values.get("rejected/keypoint_names") == "1", 15)
        assert tracks and not tracks[-1].detections  # the frame goes on, empty
    finally:
        code, out = stop(proc)
    assert code == 0, out
    assert "not a permutation of skeleton 'mouse'" in out


def test_tracker_node_tracks_mouse_detections_in_the_skeletons_order(node):
    tracks: list[Detection2DArray] = []
    pub = node.create_publisher(Detection2DArray, "/mid/detections", 10)
    node.create_subscription(Detection2DArray, "/mid/tracks", tracks.append, 10)
    values = node_diagnostics(node, "/mid/tracker_node")
    proc = start("tracker_node", ["--ros-args", "-r", "__ns:=/mid", "-p", "skeleton:=mouse"])
    try:
        assert spin_until(node, lambda: int(values.get("publishers/mid/detections", 0)), 30)
        _, frames = mouse_views(6)
        for k, frame in enumerate(frames):
            det = frame["mid"]
            det.keypoints = det.keypoints[:, [SKELETON.index[n] for n in SHUFFLED]]
            det.keypoint_names = SHUFFLED
            det.track_ids[:] = -1
            pub.publish(_msg(det))
            assert spin_until(node, lambda k=k: len(tracks) == k + 1, timeout=10), values
    finally:
        code, out = stop(proc)
    assert code == 0, out
    last = tracks[-1]
    assert list(last.keypoint_names) == list(SKELETON.keypoints)
    assert [d.track_id for d in last.detections] == [1] and last.detections[0].track_confirmed
    nose = last.detections[0].keypoints[SKELETON.index["Nose"]]
    assert (nose.x, nose.y) == pytest.approx(tuple(frames[-1]["mid"].keypoints[0, -1, :2]))
