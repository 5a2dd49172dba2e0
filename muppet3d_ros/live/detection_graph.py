"""The detection-level graph as separate processes, driven and observed from one process.

The harness of the fault scenarios (tests) and of ``muppet3d soak``.

:class:`DetectionGraph` starts one ``tracker_node`` per camera, the
``fusion_node`` (calibration from the latched topic) and a ``bag_recorder``
(``/muppet3d/poses``, ``/muppet3d/identities`` and every ``/<cam>/detections``),
then lets a ``bag_player`` (or this process) feed ``/<cam>/detections``. A
reliable subscriber here keeps every pose and identity message with its
receive time, and the latest ``/diagnostics`` of each node, so fault scenarios
can count losses and measure recovery. :func:`rewrite_bag` copies a bag with
chosen detection messages changed (skewed stamps, emptied frames).
"""

from __future__ import annotations

import json
import signal
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from ..bag.qos import is_latched
from ..bag.reader import BagReader
from ..bag.writer import BagWriter
from .graph import PLAYER_WAIT_S, LocalGraph, NodeSpec, node_specs

POSES = "/muppet3d/poses"
IDENTITIES = "/muppet3d/identities"
CALIBRATION = "/muppet3d/calibration"


def detections_topic(cam: str) -> str:
    return f"/{cam}/detections"


@dataclass
class PoseRecord:
    """One received ``AnimalPose3DArray``: receive time, stamp, ids with states, views."""

    recv_ns: int
    stamp_ns: int
    ids: tuple[int, ...]
    states: tuple[int, ...]
    cameras: tuple[str, ...]

    def confirmed(self) -> frozenset[int]:
        return frozenset(i for i, s in zip(self.ids, self.states, strict=True) if s == 1)


@dataclass
class GraphResult:
    """What a run left behind: exit codes, recorder counts, received messages, diagnostics."""

    exit_codes: dict[str, int]
    counts: dict[str, int]
    poses: list[PoseRecord]
    tables: list[Any]
    diagnostics: dict[str, dict[str, str]]
    logs: dict[str, str] = field(default_factory=dict)

    def counter(self, node: str, key: str) -> int:
        return int(self.diagnostics.get(node, {}).get(key, 0))


def rss_mb(pid: int) -> float:
    """Resident set size of a process, MB (NaN when it is gone)."""
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    except OSError:
        pass
    return float("nan")


class DetectionGraph:
    """Trackers, fusion and recorder as processes; a probe node in this process observes them.

    Use as a context manager; :meth:`finish` stops the nodes (SIGINT, trackers
    and fusion before the recorder so it keeps their last messages) and
    returns a :class:`GraphResult`.
    """

    def __init__(
        self,
        workdir: Path,
        cameras: Sequence[str],
        tracker_params: dict[str, object] | None = None,
        fusion_params: dict[str, object] | None = None,
        record: bool = True,
        calibration: str = "",
    ) -> None:
        self.workdir = Path(workdir)
        self.cameras = list(cameras)
        overrides = {
            "tracker_node": dict(tracker_params or {}),
            "fusion_node": dict(fusion_params or {}),
        }
        self.specs = [
            s
            for s in node_specs(cameras=self.cameras, calibration=calibration, overrides=overrides)
            if s.executable != "pose_node"
        ]
        self.record_dir = self.workdir / "recorded"
        if record:
            topics = [POSES, IDENTITIES, *(detections_topic(c) for c in self.cameras)]
            self.specs.append(
                NodeSpec(
                    "bag_recorder",
                    "bag_recorder",
                    params={"output": str(self.record_dir), "topics": topics},
                )
            )
        self.graph = LocalGraph(self.workdir / "logs")
        self.poses: list[PoseRecord] = []
        self.tables: list[Any] = []
        self.diagnostics: dict[str, dict[str, str]] = {}
        self.player: NodeSpec | None = None

    # ----------------------------------------------------------- lifecycle

    def __enter__(self) -> DetectionGraph:
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray
        from rclpy.executors import SingleThreadedExecutor
        from rclpy.qos import QoSProfile

        from muppet3d_ros.msg import AnimalPose3DArray, IdentityTable

        from ..nodes.qos import latched_qos

        self.graph.start_all(self.specs)
        self.context = rclpy.Context()
        rclpy.init(context=self.context)
        self.node = rclpy.create_node("graph_observer", context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.executor.add_node(self.node)
        poses = self.node.create_subscription(
            AnimalPose3DArray, POSES, self._on_poses, QoSProfile(depth=1000)
        )
        self.node.create_subscription(
            IdentityTable, IDENTITIES, self.tables.append, latched_qos(100)
        )
        self.node.create_subscription(
            DiagnosticArray, "/diagnostics", self._on_diagnostics, QoSProfile(depth=100)
        )
        missing = self.graph.wait_joined([s.fqn for s in self.specs], timeout=90)
        if missing or self.graph.dead():
            self._close_probe()
            codes = self.graph.stop_all()
            raise RuntimeError(
                f"graph did not start: missing {missing}, exited {codes}; "
                f"logs in {self.graph.log_dir}"
            )
        # The recorder subscribes once it sees the publishers; wait for it and for this
        # probe's own end of the link (matched, not only discovered).
        want_poses = 2 if any(s.executable == "bag_recorder" for s in self.specs) else 1
        ready = self.spin_until(
            lambda: (
                poses.get_publisher_count() >= 1
                and self.node.count_subscribers(POSES) >= want_poses
            ),
            timeout=30,
        )
        if not ready:
            raise RuntimeError(f"fusion outputs never matched; logs in {self.graph.log_dir}")
        return self

    def __exit__(self, *exc: object) -> None:
        if hasattr(self, "node"):
            self.finish()

    def _close_probe(self) -> None:
        import rclpy

        self.node.destroy_node()
        rclpy.shutdown(context=self.context)
        del self.node

    # ------------------------------------------------------------- driving

    def _on_poses(self, msg: Any) -> None:
        from ..messages import stamp_to_ns

        self.poses.append(
            PoseRecord(
                time.time_ns(),
                stamp_to_ns(msg.header.stamp),
                tuple(int(a.id) for a in msg.animals),
                tuple(int(a.state) for a in msg.animals),
                tuple(msg.cameras),
            )
        )

    def _on_diagnostics(self, msg: Any) -> None:
        for status in msg.status:
            # Statuses are "<node>: <task>"; the figures are kept per node.
            node = status.name.partition(": ")[0]
            self.diagnostics.setdefault(node, {}).update({kv.key: kv.value for kv in status.values})

    def spin(self, seconds: float) -> None:
        end = time.monotonic() + seconds
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=min(0.05, max(0.0, end - time.monotonic())))

    def spin_until(self, condition: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.05)
        return bool(condition())

    def play(
        self,
        bag: Path,
        rate: float = 1.0,
        loop: bool = False,
        timeout: float = 120.0,
        name: str = "bag_player",
    ) -> NodeSpec:
        """Start a player of the cameras' detections and the calibration (not waited for).

        It plays once every node reports the played topics it reads matched: a
        fusion node whose end of the latched calibration link has not matched
        yet drops the first tracks.
        """
        self.player = NodeSpec(
            "bag_player",
            name,
            params={
                "bag": str(bag),
                "rate": float(rate),
                "loop": loop,
                "topics": [CALIBRATION, *(detections_topic(c) for c in self.cameras)],
                "wait_for_subscribers": 2,
                "wait_for_nodes": [s.fqn for s in self.specs],
                "wait_timeout": PLAYER_WAIT_S,
            },
        )
        self.graph.start(self.player)
        return self.player

    def wait_player(self, timeout: float = 120.0) -> int:
        """Spin until the player exits; its exit code (None-safe: -1 on timeout)."""
        assert self.player is not None
        proc = self.graph.procs[self.player.fqn]
        self.spin_until(lambda: proc.poll() is not None, timeout)
        return -1 if proc.returncode is None else proc.returncode

    def settle(self, quiet_s: float = 1.5, timeout: float = 20.0) -> None:
        """Spin until no pose arrived for ``quiet_s`` and diagnostics are newer than that."""
        end = time.monotonic() + timeout
        last = len(self.poses)
        quiet_since = time.monotonic()
        while time.monotonic() < end:
            self.executor.spin_once(timeout_sec=0.05)
            if len(self.poses) != last:
                last, quiet_since = len(self.poses), time.monotonic()
            elif time.monotonic() - quiet_since >= quiet_s:
                return

    def kill(self, fqn: str, sig: int = signal.SIGKILL) -> int:
        """Kill one node (no clean-up), wait for it; its exit code."""
        proc = self.graph.procs[fqn]
        proc.send_signal(sig)
        return proc.wait(timeout=10)

    def restart(self, fqn: str) -> None:
        spec = next(s for s in self.specs if s.fqn == fqn)
        self.graph.start(spec)

    def crashed(self) -> dict[str, int]:
        """Graph nodes (players aside) that have exited, with their exit codes."""
        nodes = {s.fqn for s in self.specs}
        return {k: v for k, v in self.graph.dead().items() if k in nodes}

    def pid(self, fqn: str) -> int:
        return self.graph.procs[fqn].pid

    def finish(self) -> GraphResult:
        """Stop the graph in order, close the probe; what happened."""
        self.settle(quiet_s=1.5)
        codes: dict[str, int] = {}
        order = [s.fqn for s in self.specs if s.executable != "bag_recorder"]
        if self.player is not None:
            order.insert(0, self.player.fqn)
        for fqn in order:
            codes[fqn] = self.graph.stop(fqn)
        self.spin(0.5)
        for s in self.specs:
            if s.executable == "bag_recorder":
                codes[s.fqn] = self.graph.stop(s.fqn)
        self._close_probe()
        counts_file = self.record_dir / "counts.json"
        counts = json.loads(counts_file.read_text())["topics"] if counts_file.exists() else {}
        logs = {k: self.graph.log_text(k) for k in self.graph.procs}
        return GraphResult(codes, counts, self.poses, self.tables, self.diagnostics, logs)


def bag_counts(bag: Path, topics: Iterable[str]) -> dict[str, int]:
    """Message count per topic of a bag."""
    with BagReader(bag) as reader:
        return {t: reader.topics[t].message_count for t in topics if t in reader.topics}


def rewrite_bag(src: Path, dst: Path, change: Callable[[str, Any], Any | None]) -> dict[str, int]:
    """Copy a bag; ``change(topic, msg)`` may return a replacement for a detections message.

    Only ``/<cam>/detections`` messages are decoded and offered to ``change``
    (returning None keeps the original bytes). Log times stay as recorded, so
    the player publishes a changed message when the original was published
    (a rewritten header stamp is a skewed clock, not a delayed message). Every
    other message is copied raw. Returns the counts written.
    """
    from ..bag.typestore import make_typestore

    store = make_typestore()
    with BagReader(src, store) as reader, BagWriter(dst, store) as writer:
        for topic, info in reader.topics.items():
            writer.add_topic(topic, info.msgtype, latched=is_latched(info.qos))
        for message in reader.messages(list(reader.topics)):
            if message.topic.endswith("/detections") and "ground_truth" not in message.topic:
                new = change(message.topic, reader.decode(message))
                if new is not None:
                    writer.write(message.topic, message.stamp_ns, new)
                    continue
            writer.write_raw(message.topic, message.stamp_ns, message.data)
        return dict(writer.counts)
