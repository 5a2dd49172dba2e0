"""The live graph from images: the frame-set rate it sustains, one process against one per node.

A camera stand-in in this process publishes simulated JPEG frame sets (4
cameras, 10 birds, stamped with the wall clock) at a fixed rate, in real time,
into the graph with the fast pose model: either ``graph_node`` (every node in
one process, in-memory hand-over) or the separate node processes. A
subscriber here, in another process than the graph, receives
``/muppet3d/poses``: the share of frame sets fused, the latency image stamp
-> poses (p50, p99) and the CPU each graph process used. Rates rise until
fewer than 98 % of the frame sets are fused; both deployments run in the same
invocation, so their figures compare on one machine in one minute.

It also times the hand-over of one camera's detections between two nodes:
message conversion plus CDR serialisation both ways (what rclpy does between
processes, and between nodes of one process) against the in-memory hand-over.
"""

from __future__ import annotations

import os
import random
import tempfile
import time
from pathlib import Path

import cv2
import numpy as np

from ..core.calibration import save_calibration
from ..live.graph import LocalGraph, NodeSpec, node_specs
from ..sim.noise import noisy_sequence
from ..sim.render import Renderer
from ..sim.scenario import Scenario
from ..sim.sequence import generate
from .graph import _percentiles

FUSED_TARGET = 0.98
CLK_TCK = os.sysconf("SC_CLK_TCK")


def _cpu_s(pid: int, thread: int | None = None) -> float:
    """User + system CPU seconds of a process, or of one of its threads (0 once gone)."""
    path = f"/proc/{pid}/task/{thread}/stat" if thread else f"/proc/{pid}/stat"
    try:
        fields = Path(path).read_text().rsplit(")", 1)[1].split()
    except OSError:
        return 0.0
    return (int(fields[11]) + int(fields[12])) / CLK_TCK


def _cpu_counters(graph: LocalGraph) -> dict[str, tuple[int, int | None]]:
    """What to sample: each process, and graph_node's executor (main) thread on its own.

    That thread runs the trackers, the fusion and every message callback; the
    pose model infers on a thread of its own.
    """
    counters = {k.strip("/"): (p.pid, None) for k, p in graph.procs.items()}
    if "graph_node" in counters:
        pid = counters["graph_node"][0]
        counters["graph_node executor thread"] = (pid, pid)
    return counters


def _specs(cameras: list[str], calibration: Path, one_process: bool) -> list[NodeSpec]:
    if one_process:
        params = {"cameras": cameras, "calibration": str(calibration)}
        return [NodeSpec("graph_node", "graph_node", params=params)]
    return node_specs(cameras=cameras, calibration=str(calibration))


def _joined_names(cameras: list[str], one_process: bool) -> list[str]:
    names = ["/pose_node", "/fusion_node", *[f"/{c}/tracker_node" for c in cameras]]
    return ["/graph_node", *names] if one_process else names


def live_run(seq, jpegs, rate_hz: float, one_process: bool, workdir: Path) -> dict:
    """Publish ``jpegs`` (frame sets of 4 images) at ``rate_hz`` into a fresh graph."""
    import rclpy
    from rclpy.qos import QoSProfile, qos_profile_sensor_data
    from sensor_msgs.msg import CompressedImage

    from muppet3d_ros.msg import AnimalPose3DArray

    from ..messages import stamp_to_ns

    calibration = workdir / "rig.yaml"
    save_calibration(seq.rig, calibration)
    cameras = list(seq.rig.names)
    domain = random.Random(os.getpid() + int(rate_hz * 10) + one_process).randint(110, 160)
    env = {"ROS_DOMAIN_ID": str(domain), "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST"}
    kind = "one" if one_process else "many"
    graph = LocalGraph(workdir / f"logs_{kind}_{rate_hz:g}", env)
    graph.start_all(_specs(cameras, calibration, one_process))
    context = rclpy.Context()
    rclpy.init(context=context, domain_id=domain)
    node = rclpy.create_node("live_bench", context=context)
    executor = rclpy.executors.SingleThreadedExecutor(context=context)
    executor.add_node(node)
    received: list[tuple[int, int]] = []
    node.create_subscription(
        AnimalPose3DArray,
        "/muppet3d/poses",
        lambda m: received.append((time.time_ns(), stamp_to_ns(m.header.stamp))),
        QoSProfile(depth=100),
    )
    topic = "image_raw/compressed"
    pubs = {
        c: node.create_publisher(CompressedImage, f"/{c}/{topic}", qos_profile_sensor_data)
        for c in cameras
    }
    try:
        missing = graph.wait_joined(_joined_names(cameras, one_process), timeout=90)
        if missing:
            raise RuntimeError(f"graph nodes did not start: {missing}; logs in {graph.log_dir}")
        deadline = time.monotonic() + 30.0
        while any(p.get_subscription_count() == 0 for p in pubs.values()):
            if time.monotonic() > deadline:
                raise RuntimeError(f"the pose node never subscribed; logs in {graph.log_dir}")
            executor.spin_once(timeout_sec=0.1)
        # Warm-up: the model's first calls are slow; not counted.
        sent = _publish(executor, pubs, jpegs[:10], 5.0, seq)
        _spin_for(executor, 2.0)
        received.clear()
        sampled = _cpu_counters(graph)
        cpu0, t0 = {k: _cpu_s(*ids) for k, ids in sampled.items()}, time.monotonic()
        sent = _publish(executor, pubs, jpegs, rate_hz, seq)
        span = time.monotonic() - t0
        cpu = {k: 100.0 * (_cpu_s(*ids) - cpu0[k]) / span for k, ids in sampled.items()}
        _spin_for(executor, 2.0)
    finally:
        node.destroy_node()
        rclpy.shutdown(context=context)
        graph.stop_all()
    fused = {stamp for _, stamp in received if stamp in sent}
    latencies = [(recv - stamp) * 1e-9 for recv, stamp in received if stamp in sent]
    return {
        "graph": "one process (graph_node)" if one_process else "one process per node",
        "rate_hz": rate_hz,
        "frame_sets": len(sent),
        "fused_pct": 100.0 * len(fused) / len(sent),
        **_percentiles(latencies),
        "cpu_pct": ", ".join(f"{k} {v:.0f}" for k, v in sorted(cpu.items())),
        "cpu_pct_total": sum(v for k, v in cpu.items() if not k.endswith("thread")),
    }


def _publish(executor, pubs, jpegs, rate_hz, seq) -> set[int]:
    """Publish frame sets at ``rate_hz`` in real time; returns their stamps."""
    from sensor_msgs.msg import CompressedImage
    from std_msgs.msg import Header

    from ..nodes.topics import ns_to_stamp

    stamps: set[int] = set()
    period = 1.0 / rate_hz
    start = time.monotonic()
    for t, views in enumerate(jpegs):
        while (left := start + t * period - time.monotonic()) > 0:
            executor.spin_once(timeout_sec=left)
        now = time.time_ns()
        stamps.add(now)
        for c, (cam, pub) in enumerate(pubs.items()):
            header = Header(stamp=ns_to_stamp(now), frame_id=seq.rig[c].frame_id)
            pub.publish(CompressedImage(header=header, format="jpeg", data=views[cam]))
    return stamps


def _spin_for(executor, seconds: float) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)


def handover_rows(seq, frames, repeats: int) -> list[dict]:
    """One camera's 10-bird detections between two nodes: serialised against in memory."""
    from rclpy.serialization import deserialize_message, serialize_message
    from std_msgs.msg import Header

    from muppet3d_ros.msg import Detection2DArray

    from ..messages import detections_from_msg
    from ..nodes.convert import detections_to_msg
    from ..offline.pipeline import as_transmitted

    det = frames[0][0]
    header = Header(frame_id=seq.rig[0].frame_id)

    def serialised() -> None:
        data = serialize_message(detections_to_msg(det, header))
        detections_from_msg(deserialize_message(data, Detection2DArray))

    def in_memory() -> None:
        as_transmitted(det)

    rows = []
    for what, fn in (("serialised (rclpy between nodes)", serialised), ("in memory", in_memory)):
        times = []
        for _ in range(repeats):
            start = time.perf_counter()
            fn()
            times.append(time.perf_counter() - start)
        rows.append(
            {
                "what": f"hand-over of one camera's detections ({len(det)} birds), {what}",
                "ms_median": 1e3 * float(np.median(times)),
            }
        )
    rows[0]["ratio_vs_in_memory"] = rows[0]["ms_median"] / rows[1]["ms_median"]
    return rows


def run_bench(quick: bool) -> list[dict]:
    seq = generate(Scenario(n_animals=10, duration_s=4.0 if quick else 8.0, seed=11))
    frames = noisy_sequence(seq)
    rows = handover_rows(seq, frames, 50 if quick else 300)
    renderer = Renderer(seq.rig, len(seq.ids), seed=0)
    jpegs = [
        {
            cam: cv2.imencode(".jpg", renderer.render(seq, t, c))[1].tobytes()
            for c, cam in enumerate(seq.rig.names)
        }
        for t in range(len(frames))
    ]
    rates = (10.0,) if quick else (5.0, 7.5, 10.0, 12.5, 15.0, 20.0, 25.0)
    with tempfile.TemporaryDirectory() as tmp:
        for one_process in (True, False):
            for rate in rates:
                row = live_run(seq, jpegs, rate, one_process, Path(tmp))
                rows.append(row)
                if row["fused_pct"] < 100.0 * FUSED_TARGET:
                    break
    return rows
