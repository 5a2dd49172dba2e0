"""Bad start-up fails fast with what to fix; bad images never stop the pose node."""

from __future__ import annotations

import time

import cv2
import numpy as np
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from pose_fixtures import synthetic_image
from ros_process import spin_until, start, stop
from sensor_msgs.msg import CompressedImage

from muppet3d_ros.msg import Detection2DArray

BASE_NS = 1_700_000_000_000_000_000
FUSION = ["--params-file", "config/fusion.yaml"]


def fails_fast(executable: str, args: list[str], *needles: str) -> str:
    t0 = time.monotonic()
    proc = start(executable, ["--ros-args", *args])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2, out
    for needle in needles:
        assert needle in out, (needle, out)
    assert time.monotonic() - t0 < 60
    return out


def test_invalid_calibration_file(tmp_path):
    bad = tmp_path / "rig.yaml"
    bad.write_text("cameras: [this is: not, a calibration\n")
    fails_fast("fusion_node", [*FUSION, "-p", f"calibration:={bad}"], "[ERROR]", str(bad))


def test_a_start_up_error_reaches_rosout(tmp_path):
    from rcl_interfaces.msg import Log
    from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

    bad = tmp_path / "rig.yaml"
    bad.write_text("world_frame: world\n")
    rclpy.init()
    node = rclpy.create_node("startup_rosout_probe")
    logs: list[Log] = []
    qos = QoSProfile(
        depth=1000,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
    node.create_subscription(Log, "/rosout", logs.append, qos)
    try:
        proc = start("fusion_node", ["--ros-args", *FUSION, "-p", f"calibration:={bad}"])

        def logged() -> bool:
            return any(m.name == "fusion_node" and m.level == Log.ERROR for m in logs)

        assert spin_until(node, lambda: logged() or proc.poll() is not None, timeout=60)
        spin_until(node, logged, timeout=2.0)
        out, _ = proc.communicate(timeout=30)
        code = proc.returncode
    finally:
        node.destroy_node()
        rclpy.try_shutdown()
    assert code == 2, out
    errors = [m.msg for m in logs if m.name == "fusion_node" and m.level == Log.ERROR]
    assert errors and str(bad) in errors[0], (errors, out)


def test_calibration_without_cameras(tmp_path):
    empty = tmp_path / "rig.yaml"
    empty.write_text("world_frame: world\n")
    fails_fast("fusion_node", [*FUSION, "-p", f"calibration:={empty}"], "[ERROR]", str(empty))


def test_corrupt_weights_file(tmp_path):
    bad = tmp_path / "fast.pt"
    bad.write_bytes(b"\x00not a checkpoint" * 10)
    fails_fast("pose_node", ["-p", f"weights:={bad}"], "[ERROR]", "fast.pt")


def test_recorder_will_not_overwrite(tmp_path):
    fails_fast("bag_recorder", ["-p", f"output:={tmp_path}"], "exists already")


def test_pose_node_survives_corrupt_and_empty_images(weights):
    rclpy.init()
    node = rclpy.create_node("robust_pose_probe")
    got: list[Detection2DArray] = []
    diags: dict[str, str] = {}
    node.create_subscription(Detection2DArray, "/cam0/detections", got.append, 50)
    node.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: [diags.update({kv.key: kv.value for kv in s.values}) for s in m.status],
        50,
    )
    pub = node.create_publisher(CompressedImage, "/cam0/image_raw/compressed", 10)
    proc = start(
        "pose_node",
        [
            "--ros-args",
            "-p",
            f"weights:={weights}",
            "-p",
            "cameras:=[cam0]",
            "-p",
            "input_reliability:=reliable",
            "-p",
            "batch_wait_s:=0.0",
        ],
    )
    try:
        assert spin_until(node, lambda: pub.get_subscription_count() > 0, timeout=60)
        good = cv2.imencode(".jpg", synthetic_image(np.random.default_rng(1), 2)[0])[1].tobytes()
        bad = [b"", b"\xff\xd8\xff\xe0 truncated", bytes(range(256)) * 4, good[: len(good) // 3]]
        for k, data in enumerate([*bad, good]):
            msg = CompressedImage(format="jpeg", data=data)
            msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(BASE_NS + k * 10**8, 10**9)
            pub.publish(msg)
            spin_until(node, lambda: False, timeout=0.5)
        assert spin_until(node, lambda: len(got) >= 1, timeout=30), "good frame not served"
        assert spin_until(
            node,
            lambda: sum(int(v) for k, v in diags.items() if k.startswith("rejected/")) >= 3,
            10,
        ), diags
        assert proc.poll() is None
        code, out = stop(proc)
        assert code == 0, out
        assert "frame skipped" in out
    finally:
        if proc.poll() is None:
            stop(proc)
        node.destroy_node()
        rclpy.try_shutdown()
