"""The pose node on the sample bag per model and backend: the frame sets it delivers per second.

The sample bag's 120 frame sets (4 cameras, 640x360 JPEG) are published at the
recorded 30 fps, twice over, into one pose node process serving all four
cameras (threads 2); a subscriber here counts ``/<cam>/detections``. The node
sheds whole captures it cannot take, so the rate it delivers is the rate it
sustains on this machine (at most 30). Models: the fast model in PyTorch and in
ONNX Runtime, and the fast network re-headed as a YOLO-pose export and as a
top-down pipeline (:mod:`muppet3d_ros.models.reference_layouts`).
"""

from __future__ import annotations

import os
import random
import tempfile
import time
from pathlib import Path

from ..bag.messages import image_topic
from ..bag.reader import BagReader
from ..live.graph import LocalGraph, NodeSpec
from ..models.factory import default_weights
from ..models.onnx_export import export_layout
from .graph import ros_probe, spin_for, spin_until

SAMPLE_BAG = Path(__file__).resolve().parents[2] / "bags" / "sample" / "bag"
RATE_HZ = 30.0


def _frame_sets(bag: Path) -> tuple[list[str], list[list[bytes]]]:
    with BagReader(bag) as reader:
        cams = sorted(t.split("/")[1] for t in reader.topics if t.endswith("image_raw/compressed"))
        by_cam: dict[str, list[bytes]] = {c: [] for c in cams}
        for m in reader.messages([image_topic(c, raw=False) for c in cams]):
            by_cam[m.topic.split("/")[1]].append(bytes(reader.decode(m).data))
    n = min(len(v) for v in by_cam.values())
    return cams, [[by_cam[c][t] for c in cams] for t in range(n)]


def _run(spec: NodeSpec, cams: list[str], sets: list[list[bytes]], workdir: Path) -> dict:
    from builtin_interfaces.msg import Time
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage
    from std_msgs.msg import Header

    from muppet3d_ros.msg import Detection2DArray

    from ..messages import ns_to_stamp

    env = {
        "ROS_DOMAIN_ID": str(random.Random(os.getpid()).randint(161, 200)),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    graph = LocalGraph(workdir / "logs", env)
    graph.start_all([spec])
    received = {c: 0 for c in cams}
    try:
        with ros_probe(env, "pose_node_bench") as (node, executor):
            for c in cams:
                node.create_subscription(
                    Detection2DArray,
                    f"/{c}/detections",
                    lambda _m, c=c: received.__setitem__(c, received[c] + 1),
                    QoSProfile(depth=100),
                )
            pubs = [
                node.create_publisher(
                    CompressedImage, image_topic(c, raw=False), qos_profile_sensor_data
                )
                for c in cams
            ]
            missing = graph.wait_joined([spec.fqn], timeout=120)
            if missing:
                raise RuntimeError(f"pose node did not start; logs in {graph.log_dir}")
            time.sleep(2.0)  # discovery
            for t in range(10):  # warm-up sets, not counted
                _publish(pubs, sets[t], ns_to_stamp(time.time_ns(), Time), Header, CompressedImage)
                executor.spin_once(timeout_sec=0.2)
            spin_for(executor, 1.0)
            for c in cams:
                received[c] = 0
            frames = sets * 2
            t0 = time.monotonic()
            for t, views in enumerate(frames):
                spin_until(executor, t0 + t / RATE_HZ)
                _publish(pubs, views, ns_to_stamp(time.time_ns(), Time), Header, CompressedImage)
            duration = time.monotonic() - t0
            spin_for(executor, 1.0)
    finally:
        graph.stop_all()
    delivered = min(received.values())
    return {
        "sets_in": len(frames),
        "sets_out": delivered,
        "sets/s": delivered / duration,
        "images/s": sum(received.values()) / duration,
    }


def _publish(pubs, views: list[bytes], stamp, header_type, msg_type) -> None:
    for c, (pub, data) in enumerate(zip(pubs, views, strict=True)):
        header = header_type(stamp=stamp, frame_id=f"cam{c}_optical_frame")
        pub.publish(msg_type(header=header, format="jpeg", data=data))


def run_bench(quick: bool) -> list[dict]:
    cams, sets = _frame_sets(SAMPLE_BAG)
    if quick:
        sets = sets[:60]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        weights = default_weights("fast")
        models = {
            "fast (torch)": {"model": "fast", "backend": "torch"},
            "fast (onnxruntime)": {"model": "fast", "backend": "onnxruntime"},
        }
        for layout in ("yolo_pose", "top_down"):
            card = export_layout(weights, layout, Path(tmp) / layout)
            models[f"{layout} (onnxruntime)"] = {"model": "onnx", "weights": str(card)}
        for name, params in models.items():
            spec = NodeSpec(
                "pose_node",
                "pose_node",
                params={**params, "cameras": cams, "threads": 2, "device": "cpu"},
            )
            workdir = Path(tmp) / name.split()[0]
            workdir.mkdir(exist_ok=True)
            rows.append(
                {
                    "stage": name,
                    "settings": "4 cameras at 30 fps, threads 2",
                    **_run(spec, cams, sets, workdir),
                }
            )
    return rows
