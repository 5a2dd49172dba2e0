"""End-to-end latency over DDS and the fastest offline replay.

Latency: a camera stand-in in this process publishes simulated frames stamped
with the wall clock at the camera rate; the real graph (separate processes)
processes them; a subscriber here receives ``/muppet3d/poses`` and takes
``receive time - header stamp``. Two entry points: detections (tracker +
fusion + DDS only) and JPEG images (the pose model in front), each without and
with ``pose_follower`` on the predicted stream (its image-to-head-pose latency
from its diagnostics, the stream's rate as received here). Throughput: the
offline pipeline over the same frames, as fast as the machine allows.
"""

from __future__ import annotations

import contextlib
import os
import random
import tempfile
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from ..core.calibration import save_calibration
from ..live.graph import LocalGraph, NodeSpec, node_specs
from ..offline.pipeline import Pipeline
from ..sim.noise import noisy_sequence
from ..sim.scenario import Scenario
from ..sim.sequence import generate


@contextlib.contextmanager
def ros_probe(env: dict[str, str], name: str) -> Iterator[tuple[Any, Any]]:
    """A node ``name`` of its own rclpy context, with ``env`` (the graph's domain) set
    while it lives -> ``(node, executor)``; the environment is restored after."""
    import rclpy

    previous = {k: os.environ.get(k) for k in env}
    os.environ.update(env)
    context = rclpy.Context()
    rclpy.init(context=context)
    node = rclpy.create_node(name, context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    try:
        yield node, executor
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
        for k, v in previous.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def spin_until(executor: Any, deadline: float) -> None:
    """Spin ``executor`` until ``time.monotonic()`` reaches ``deadline``."""
    while (left := deadline - time.monotonic()) > 0:
        executor.spin_once(timeout_sec=min(left, 0.05))


def spin_for(executor: Any, seconds: float) -> None:
    """Spin ``executor`` for ``seconds`` of wall time."""
    spin_until(executor, time.monotonic() + seconds)


def _percentiles(samples: list[float]) -> dict[str, float]:
    if not samples:
        return {"latency_ms_median": float("nan"), "latency_ms_p99": float("nan")}
    arr = np.asarray(samples) * 1e3
    return {
        "latency_ms_median": float(np.median(arr)),
        "latency_ms_p99": float(np.percentile(arr, 99)),
    }


def _offline_fps(seq, frames) -> float:
    pipeline = Pipeline(seq.rig, seq.rig.names)
    start = time.perf_counter()
    for views in frames:
        for det in views:
            pipeline.push(det)
    pipeline.finish()
    return len(frames) / (time.perf_counter() - start)


def _latency_run(
    seq, frames, source: str, rate_hz: float, workdir: Path, jpegs=None, follower: bool = True
) -> dict[str, float]:
    """Publish ``frames`` at ``rate_hz`` into a fresh graph; latency of what comes out.

    With ``follower``, the pose follower runs on the predicted stream, as a closed-loop
    experiment runs it (the fusion then learns motions and predicts at its rate)."""
    from diagnostic_msgs.msg import DiagnosticArray
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage
    from std_msgs.msg import Header

    from muppet3d_ros.msg import AnimalPose3DArray, Detection2DArray, PredictedPose3DArray

    from ..messages import stamp_to_ns
    from ..nodes.convert import detections_to_msg
    from ..nodes.topics import ns_to_stamp

    calibration = workdir / "rig.yaml"
    save_calibration(seq.rig, calibration)
    cameras = seq.rig.names
    env = {
        "ROS_DOMAIN_ID": str(random.Random(os.getpid() + int(rate_hz)).randint(110, 160)),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    specs = [
        s
        for s in node_specs(cameras=cameras, calibration=str(calibration))
        if source == "images" or s.executable != "pose_node"
    ]
    if follower:  # the downstream template a stimulus node copies
        specs.append(NodeSpec("pose_follower", "pose_follower"))
    graph = LocalGraph(workdir / f"logs_{source}_{rate_hz:g}_{follower}", env)
    graph.start_all(specs)
    latencies: list[float] = []
    reported: dict[str, str] = {}  # the follower's newest diagnostics with its latency
    predicted: list[int] = []  # receive times (monotonic) of the predicted stream

    def age(msg: Any) -> float:
        return (time.time_ns() - stamp_to_ns(msg.header.stamp)) * 1e-9

    try:
        with ros_probe(env, "latency_bench") as (node, executor):
            node.create_subscription(
                AnimalPose3DArray,
                "/muppet3d/poses",
                lambda m: latencies.append(age(m)),
                QoSProfile(depth=100),
            )

            def on_diagnostics(msg: DiagnosticArray) -> None:
                # A head pose from a prediction is stamped with the predicted instant: the
                # follower itself measures from the source images' stamp.
                for status in msg.status:
                    values = {kv.key: kv.value for kv in status.values}
                    if "image_to_head_pose_ms_median" in values:
                        reported.update(values)

            node.create_subscription(
                DiagnosticArray, "/diagnostics", on_diagnostics, QoSProfile(depth=100)
            )
            if follower:  # a subscription here alone would start the predictions
                node.create_subscription(
                    PredictedPose3DArray,
                    "/muppet3d/predicted",
                    lambda m: predicted.append(time.monotonic_ns()),
                    QoSProfile(depth=100),
                )
            if source == "images":
                pubs = {
                    c: node.create_publisher(
                        CompressedImage, f"/{c}/image_raw/compressed", qos_profile_sensor_data
                    )
                    for c in cameras
                }
            else:
                pubs = {
                    c: node.create_publisher(Detection2DArray, f"/{c}/detections", 10)
                    for c in cameras
                }
            missing = graph.wait_joined([s.fqn for s in specs], timeout=90)
            if missing:
                raise RuntimeError(f"graph nodes did not start: {missing}; logs in {graph.log_dir}")
            time.sleep(2.0)  # discovery between the stand-in camera and the graph
            period = 1.0 / rate_hz
            t0 = time.monotonic()
            for t, views in enumerate(frames):
                spin_until(executor, t0 + t * period)
                stamp = ns_to_stamp(time.time_ns())
                for c, cam in enumerate(cameras):
                    header = Header(stamp=stamp, frame_id=seq.rig[c].frame_id)
                    if source == "images":
                        msg = CompressedImage(header=header, format="jpeg", data=jpegs[t][c])
                    else:
                        msg = detections_to_msg(views[c], header)
                    pubs[cam].publish(msg)
            spin_for(executor, 3.0)
    finally:
        graph.stop_all()
    return {
        **_percentiles(latencies[5:]),  # the first sets wait out discovery and start-up
        "frames_in": len(frames),
        "poses_out": len(latencies),
        "head_pose_ms_median": float(reported.get("image_to_head_pose_ms_median", "nan")),
        "head_pose_ms_p99": float(reported.get("image_to_head_pose_ms_p99", "nan")),
        "predicted_hz": _rate_hz(predicted),
    }


def _rate_hz(receive_ns: list[int]) -> float:
    """Median rate of a stream from its receive times, while it flowed."""
    if len(receive_ns) < 3:
        return float("nan")
    return float(1e9 / np.median(np.diff(receive_ns)))


def run_bench(quick: bool) -> list[dict]:
    seq = generate(Scenario(n_animals=10, duration_s=4.0 if quick else 10.0, seed=11))
    frames = noisy_sequence(seq)
    rows = [
        {
            "what": "offline replay, detections -> 3D (no DDS)",
            "frames_per_s": _offline_fps(seq, frames),
        }
    ]
    with tempfile.TemporaryDirectory() as tmp:
        for follower in (False, True):
            res = _latency_run(seq, frames, "detections", 30.0, Path(tmp), follower=follower)
            beside = ", pose_follower on the predicted stream" if follower else ""
            rows.append({"what": f"DDS graph, detections at 30 Hz -> 3D{beside}", **res})
        from ..sim.render import Renderer

        renderer = Renderer(seq.rig, len(seq.ids), seed=0)
        n = min(len(frames), 60 if quick else 150)
        jpegs = [
            [cv2.imencode(".jpg", renderer.render(seq, t, c))[1].tobytes() for c in range(4)]
            for t in range(n)
        ]
        for rate, follower in ((5.0, False), (5.0, True), (30.0, True)):
            res = _latency_run(seq, frames[:n], "images", rate, Path(tmp), jpegs, follower)
            beside = ", pose_follower on the predicted stream" if follower else ""
            rows.append({"what": f"DDS graph, 4 JPEG cameras at {rate:g} Hz -> 3D{beside}", **res})
    return rows
