"""The tracker node as a real process over loopback DDS: ids, headers, bad input, parameters."""

from __future__ import annotations

import math
import signal

import pytest
import rclpy
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.qos import qos_profile_sensor_data
from ros_process import STARTUP_S, matched_both_ways, node_diagnostics, spin_until, start, stop

from muppet3d_ros.core.keypoints import KEYPOINT_NAMES
from muppet3d_ros.msg import Detection2D, Detection2DArray, Keypoint2D

NS = "/cam0"
FRAME_NS = 33_333_333


def detection(cx: float, cy: float, n_keypoints: int = len(KEYPOINT_NAMES)) -> Detection2D:
    kps = [Keypoint2D(x=cx + i, y=cy - i, confidence=0.9) for i in range(n_keypoints)]
    return Detection2D(
        x1=cx - 20.0,
        y1=cy - 20.0,
        x2=cx + 20.0,
        y2=cy + 20.0,
        score=0.9,
        keypoints=kps,
        track_id=-1,
    )


def message(k: int, dets: list[Detection2D]) -> Detection2DArray:
    msg = Detection2DArray(camera_name="cam0", image_width=640, image_height=480)
    msg.header.frame_id = "cam0_optical_frame"
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(1_000_000_000 + k * FRAME_NS, 10**9)
    msg.keypoint_names = list(KEYPOINT_NAMES)
    msg.detections = dets
    return msg


@pytest.fixture()
def node():
    rclpy.init()
    n = rclpy.create_node("tracker_node_test")
    yield n
    n.destroy_node()
    rclpy.try_shutdown()


def set_parameter(node, client, name: str, value: object):
    if isinstance(value, bool):
        pv = ParameterValue(type=ParameterType.PARAMETER_BOOL, bool_value=value)
    else:
        pv = ParameterValue(type=ParameterType.PARAMETER_DOUBLE, double_value=float(value))
    future = client.call_async(SetParameters.Request(parameters=[Parameter(name=name, value=pv)]))
    assert spin_until(node, future.done, timeout=10)
    return future.result().results[0]


def tracker_counters(node) -> dict[str, str]:
    """The tracker node's latest diagnostics values, kept up to date while ``node`` spins."""
    return node_diagnostics(node, f"{NS}/tracker_node")


def test_tracker_node_tracks_keeps_headers_survives_bad_input_and_exits_cleanly(node) -> None:
    received: list[Detection2DArray] = []
    counters = tracker_counters(node)
    pub = node.create_publisher(Detection2DArray, f"{NS}/detections", 10)
    # A best-effort publisher cannot reach the node's reliable subscription: it must say so.
    node.create_publisher(Detection2DArray, f"{NS}/detections", qos_profile_sensor_data)
    sub = node.create_subscription(Detection2DArray, f"{NS}/tracks", received.append, 10)
    proc = start(
        "tracker_node", ["--ros-args", "-r", f"__ns:={NS}", "--params-file", "config/tracker.yaml"]
    )
    try:
        assert spin_until(
            node, lambda: matched_both_ways(counters, [pub], [sub]), timeout=STARTUP_S
        ), f"tracker node never matched: {counters}"
        sent = []
        for k in range(8):
            msg = message(k, [detection(100.0 + 5 * k, 100.0), detection(400.0 - 5 * k, 300.0)])
            if k == 5:
                # One broken box and one short keypoint list among good detections.
                bad_box = detection(250.0, 50.0)
                bad_box.x2 = math.nan
                msg.detections += [bad_box, detection(500.0, 400.0, n_keypoints=5)]
            sent.append(msg)
            pub.publish(msg)
            assert spin_until(node, lambda k=k: len(received) == k + 1, timeout=10), (
                f"no tracks for frame {k}"
            )
        pub.publish(sent[-1])  # duplicate stamp: dropped, not tracked twice

        client = node.create_client(SetParameters, f"{NS}/tracker_node/set_parameters")
        assert client.wait_for_service(timeout_sec=10)
        assert not set_parameter(node, client, "iou_threshold", 1.5).successful
        assert set_parameter(node, client, "iou_threshold", 0.2).successful

        pub.publish(message(8, [detection(140.0, 100.0), detection(360.0, 300.0)]))
        assert spin_until(node, lambda: len(received) == 9, timeout=10)
        pub.publish(message(0, [detection(100.0, 100.0)]))  # the bag looped
        assert spin_until(node, lambda: len(received) == 10, timeout=10)
        assert spin_until(node, lambda: counters.get("frames") == "11", timeout=10), counters
    finally:
        code, out = stop(proc)
    assert code == 0, out
    looped = received.pop()
    assert [d.track_id for d in looped.detections] == [3]  # a fresh track, a fresh ID
    assert "tracker reset" in out
    assert counters["rejected/boxes"] == "1" and counters["rejected/structure"] == "1"
    assert counters["dropped/duplicate_stamp"] == "1" and counters["resets/stamp_backwards"] == "1"
    assert int(counters["qos/incompatible"]) >= 1
    assert f"incompatible QoS on {NS}/detections" in out and "input_reliability" in out

    for msg_in, msg_out in zip(sent, received, strict=False):
        assert msg_out.header.stamp == msg_in.header.stamp
        assert msg_out.header.frame_id == "cam0_optical_frame"
    for msg_out in received:
        ids = [d.track_id for d in msg_out.detections]
        assert ids == [1, 2], ids  # bird at x~100 is 1, bird at x~400 is 2, every frame
        assert all(d.track_confirmed for d in msg_out.detections)
        assert msg_out.detections[0].keypoints[1].x == pytest.approx(msg_out.detections[0].x1 + 21)
    assert len(received) == 9
    assert "detection 2: boxes: box corner is NaN" in out
    assert "keypoints has 5 entries" in out
    assert "same stamp" in out
    assert "SORT settings changed" in out and "iou_threshold=0.2" in out


def test_bad_parameter_stops_start_up_with_exit_2_and_a_message() -> None:
    proc = start("tracker_node", ["--ros-args", "-r", f"__ns:={NS}", "-p", "iou_threshold:=1.5"])
    out, _ = proc.communicate(timeout=20)
    assert proc.returncode == 2, out
    assert "iou_threshold (1.5) must be in [0, 1]" in out


def test_messages_overwritten_in_a_stalled_node_are_counted(node) -> None:
    """A node too slow for its queue loses messages in DDS; it must count them."""
    received: list[Detection2DArray] = []
    counters = tracker_counters(node)
    pub = node.create_publisher(Detection2DArray, f"{NS}/detections", 10)
    sub = node.create_subscription(Detection2DArray, f"{NS}/tracks", received.append, 100)
    proc = start(
        "tracker_node",
        ["--ros-args", "-r", f"__ns:={NS}", "-p", "queue_depth:=5"],
    )
    try:
        assert spin_until(
            node, lambda: matched_both_ways(counters, [pub], [sub]), timeout=STARTUP_S
        ), f"tracker node never matched: {counters}"
        pub.publish(message(0, [detection(100.0, 100.0)]))
        assert spin_until(node, lambda: len(received) == 1, timeout=10)
        proc.send_signal(signal.SIGSTOP)  # the node stalls; its queue holds 5
        try:
            for k in range(1, 31):
                pub.publish(message(k, [detection(100.0 + k, 100.0)]))
            spin_until(node, lambda: False, timeout=0.5)
        finally:
            proc.send_signal(signal.SIGCONT)
        assert spin_until(node, lambda: len(received) >= 2, timeout=10)
        # Diagnostics come once a second: wait for one that has seen the backlog.
        assert spin_until(node, lambda: "not_received/detections" in counters, timeout=10)
        spin_until(node, lambda: False, timeout=1.5)
    finally:
        code, out = stop(proc)
    assert code == 0, out
    # Every one of the 31 messages was either tracked or counted as never received.
    frames = int(counters["frames"])
    assert frames < 31
    assert int(counters["not_received/detections"]) == 31 - frames, counters


def test_one_tracker_node_serves_several_cameras(node) -> None:
    cams = ["cam0", "cam1"]
    received: dict[str, list[Detection2DArray]] = {c: [] for c in cams}
    counters = node_diagnostics(node, "/tracker_node")
    pubs = [node.create_publisher(Detection2DArray, f"/{c}/detections", 10) for c in cams]
    subs = [
        node.create_subscription(Detection2DArray, f"/{c}/tracks", received[c].append, 10)
        for c in cams
    ]
    proc = start("tracker_node", ["--ros-args", "-p", "cameras:=[cam0, cam1]"])
    try:
        assert spin_until(
            node, lambda: matched_both_ways(counters, pubs, subs), timeout=STARTUP_S
        ), f"tracker node never matched: {counters}"
        for k in range(5):
            # Different scenes per camera: each camera's SORT must keep its own tracks.
            pubs[0].publish(message(k, [detection(100.0 + 5 * k, 100.0)]))
            pubs[1].publish(message(k, [detection(400.0, 300.0), detection(200.0, 50.0)]))
            assert spin_until(
                node, lambda k=k: all(len(r) == k + 1 for r in received.values()), timeout=10
            ), f"no tracks for frame {k}: {[len(r) for r in received.values()]}"
    finally:
        code, out = stop(proc)
    assert code == 0, out
    assert [d.track_id for d in received["cam0"][-1].detections] == [1]
    assert sorted(d.track_id for d in received["cam1"][-1].detections) == [1, 2]
