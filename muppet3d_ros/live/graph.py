"""The node graph as data, and a runner that starts it as separate processes.

``launch/muppet3d.launch.py`` turns :func:`node_specs` into ``launch_ros`` nodes
for ``ros2 launch``; :class:`LocalGraph` starts the same specs as processes
where there is no launch system (these machines, the demo, end-to-end tests).
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import yaml

PACKAGE = "muppet3d_ros"
STACK_DUMP_WAIT_S = 2.0
# How long a replay waits for the graph's first nodes (a pose node loading its model).
PLAYER_WAIT_S = 60.0
# Node parameters for a paced replay. The player is never more than a few frame
# sets ahead of the graph, so waiting longer for a set's last view costs no
# frame set; the real-time waits (20 and 100 ms) would let a busy machine's
# hiccup split a batch or a frame set, and the replay's output would then
# depend on the machine's load.
PACED_REPLAY = {"pose_node": {"batch_wait_s": 0.25}, "fusion_node": {"sync.deadline_s": 0.5}}


def share_dir() -> Path:
    """The package's share directory: the source tree in a checkout, else the install."""
    source = Path(__file__).resolve().parents[2]
    if (source / "config" / "graph.yaml").exists():
        return source
    from ament_index_python.packages import get_package_share_directory

    return Path(get_package_share_directory(PACKAGE))


@dataclass
class NodeSpec:
    """One node of the graph: which executable, under which name and namespace, with what."""

    executable: str
    name: str
    namespace: str = ""
    params_files: list[str] = field(default_factory=list)
    params: dict[str, object] = field(default_factory=dict)

    @property
    def fqn(self) -> str:
        """Fully qualified node name, as the ROS graph lists it."""
        return f"{self.namespace.rstrip('/')}/{self.name}" if self.namespace else f"/{self.name}"

    def ros_args(self) -> list[str]:
        """``--ros-args`` for a process running this node."""
        args = ["--ros-args", "-r", f"__node:={self.name}"]
        if self.namespace:
            args += ["-r", f"__ns:={self.namespace}"]
        for path in self.params_files:
            args += ["--params-file", path]
        for key, value in self.params.items():
            args += ["-p", f"{key}:={yaml.safe_dump(value, default_flow_style=True).strip()}"]
            if args[-1].endswith("\n..."):
                args[-1] = args[-1][: -len("\n...")]
        return args


def load_graph_config(path: Path | None = None) -> dict:
    """``config/graph.yaml`` (or ``path``)."""
    path = path or share_dir() / "config" / "graph.yaml"
    with open(path, encoding="utf-8") as f:
        return yaml.safe_load(f)


def node_specs(
    cameras: Sequence[str] | None = None,
    calibration: str | None = None,
    compressed: bool = True,
    batch_pose: bool | None = None,
    overrides: dict[str, dict[str, object]] | None = None,
    paced: bool = False,
) -> list[NodeSpec]:
    """Pose, tracker and fusion nodes for ``cameras`` (default: those in graph.yaml).

    ``overrides`` maps an executable name to extra parameters for every node of it;
    ``paced``: the nodes are fed by a paced replay (:data:`PACED_REPLAY`).
    """
    graph = load_graph_config()
    config = share_dir() / "config"
    cameras = list(cameras or graph["cameras"])
    calibration = graph.get("calibration", "") if calibration is None else calibration
    batch = graph.get("batch_pose", True) if batch_pose is None else batch_pose
    extra = overrides or {}

    waits = PACED_REPLAY if paced else {}

    def params(executable: str, **base: object) -> dict[str, object]:
        return {**base, **waits.get(executable, {}), **extra.get(executable, {})}

    pose_file = [str(config / "pose.yaml")]
    specs: list[NodeSpec] = []
    if batch:
        specs.append(
            NodeSpec(
                "pose_node",
                "pose_node",
                params_files=pose_file,
                params=params("pose_node", cameras=cameras, compressed=compressed),
            )
        )
    for cam in cameras:
        if not batch:
            specs.append(
                NodeSpec(
                    "pose_node",
                    "pose_node",
                    f"/{cam}",
                    pose_file,
                    params("pose_node", compressed=compressed),
                )
            )
        specs.append(
            NodeSpec(
                "tracker_node",
                "tracker_node",
                f"/{cam}",
                [str(config / "tracker.yaml")],
                params("tracker_node"),
            )
        )
    specs.append(
        NodeSpec(
            "fusion_node",
            "fusion_node",
            params_files=[str(config / "fusion.yaml")],
            params=params("fusion_node", cameras=cameras, calibration=calibration),
        )
    )
    return specs


def player_spec(
    bag: str | Path,
    graph: Sequence[NodeSpec],
    cameras: Sequence[str] | None = None,
    compressed: bool | None = None,
    detections: bool = False,
    **params: object,
) -> NodeSpec:
    """The bag player of a replay into ``graph``: what the cameras gave, once its readers listen.

    It plays images (or, with ``detections``, the recorded detections), camera_info,
    calibration and tf (:func:`~muppet3d_ros.bag.replay.replay_topics`), and starts
    when every node of ``graph`` reports each played topic it reads matched at its
    end; ``params`` adds player parameters (``rate``, ``paced``, ...).
    """
    from ..bag.replay import bag_replay_topics

    return NodeSpec(
        "bag_player",
        "bag_player",
        params={
            "bag": str(bag),
            "topics": bag_replay_topics(bag, detections, cameras, compressed),
            "wait_for_subscribers": 1,
            "wait_for_nodes": [s.fqn for s in graph],
            "wait_timeout": PLAYER_WAIT_S,
            **params,
        },
    )


class LocalGraph:
    """Starts node specs as child processes, waits for them to join, stops them with SIGINT."""

    def __init__(self, log_dir: Path, env: dict[str, str] | None = None) -> None:
        self.log_dir = Path(log_dir)
        self.log_dir.mkdir(parents=True, exist_ok=True)
        self.env = {**os.environ, "PYTHONUNBUFFERED": "1", **(env or {})}
        self.procs: dict[str, subprocess.Popen] = {}
        self._logs: dict[str, object] = {}

    @staticmethod
    def executable(name: str) -> str:
        """Path of a node executable installed beside this interpreter, or found on PATH."""
        local = Path(sys.executable).parent / name
        return str(local) if local.exists() else name

    def start(self, spec: NodeSpec) -> subprocess.Popen:
        key = spec.fqn
        log = open(self.log_dir / f"{key.strip('/').replace('/', '.')}.log", "w")  # noqa: SIM115
        proc = subprocess.Popen(
            [self.executable(spec.executable), *spec.ros_args()],
            env=self.env,
            stdout=log,
            stderr=subprocess.STDOUT,
        )
        self.procs[key], self._logs[key] = proc, log
        return proc

    def start_all(self, specs: Iterable[NodeSpec]) -> None:
        for spec in specs:
            self.start(spec)

    def log_text(self, fqn: str) -> str:
        path = self.log_dir / f"{fqn.strip('/').replace('/', '.')}.log"
        return path.read_text(errors="replace") if path.exists() else ""

    def teardown_hung(self, fqn: str) -> bool:
        """Whether node ``fqn`` left through the teardown watchdog (see ``nodes.lifecycle.run``).

        Destroying DDS entities now and then blocks inside the middleware. The node
        has closed what it owns by then; it prints where the middleware was stuck
        and exits, with its own code when the interpreter can still run the
        watchdog, with code 1 from ``faulthandler`` when the stuck call holds the
        interpreter lock. Either way its work was done.
        """
        log = self.log_text(fqn)
        stuck = "middleware teardown did not finish" in log or "Timeout (" in log
        return stuck and "in destroy_node" in log

    def unclean_exits(self, codes: dict[str, int]) -> dict[str, int]:
        """The nodes of ``codes`` that failed: a non-zero exit not from a hung teardown."""
        return {f: c for f, c in codes.items() if c != 0 and not self.teardown_hung(f)}

    def failure_report(self, codes: dict[str, int], chars: int = 3000) -> str:
        """Exit codes, and the end of the log of every node that did not exit 0."""
        tails = [
            f"--- {fqn} exited {code}:\n{self.log_text(fqn)[-chars:]}"
            for fqn, code in codes.items()
            if code != 0
        ]
        return "\n".join([str(codes), *tails])

    def dead(self) -> dict[str, int]:
        """Processes that have exited, with their exit codes."""
        return {k: p.returncode for k, p in self.procs.items() if p.poll() is not None}

    def wait_joined(self, names: Iterable[str], timeout: float = 60.0) -> list[str]:
        """Wait until every node name appears in the ROS graph; returns those still missing."""
        import rclpy

        wanted = set(names)
        context = rclpy.Context()
        domain = self.env.get("ROS_DOMAIN_ID")
        rclpy.init(context=context, domain_id=int(domain) if domain else None)
        probe = rclpy.create_node("graph_probe", context=context)
        try:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline:
                seen = {f"{ns.rstrip('/')}/{n}" for n, ns in probe.get_node_names_and_namespaces()}
                missing = sorted(wanted - seen)
                if not missing or self.dead():
                    return missing
                time.sleep(0.2)
            return missing
        finally:
            probe.destroy_node()
            rclpy.shutdown(context=context)

    def wait_matched(self, wanted: dict[str, list[str]], timeout: float = 60.0) -> list[str]:
        """Wait until each node reports a matched endpoint for each of its keys.

        ``wanted`` maps a node's name to diagnostics keys such as
        ``publishers/cam0/tracks``: DDS discovery finishes at the two ends of a
        link at different times, and what a node publishes before its reader
        has matched is lost. Returns the ``node: key`` pairs still unmatched.
        """
        import rclpy
        from diagnostic_msgs.msg import DiagnosticArray

        values: dict[str, dict[str, str]] = {fqn: {} for fqn in wanted}

        def on_diagnostics(msg: DiagnosticArray) -> None:
            for status in msg.status:
                fqn = status.name.partition(": ")[0]
                if fqn in values:
                    values[fqn].update({kv.key: kv.value for kv in status.values})

        def missing() -> list[str]:
            return [
                f"{fqn}: {key}"
                for fqn, keys in wanted.items()
                for key in keys
                if int(values[fqn].get(key, "0") or 0) < 1
            ]

        context = rclpy.Context()
        domain = self.env.get("ROS_DOMAIN_ID")
        rclpy.init(context=context, domain_id=int(domain) if domain else None)
        probe = rclpy.create_node("graph_link_probe", context=context)
        probe.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
        executor = rclpy.executors.SingleThreadedExecutor(context=context)
        executor.add_node(probe)
        try:
            deadline = time.monotonic() + timeout
            while missing() and time.monotonic() < deadline and not self.dead():
                executor.spin_once(timeout_sec=0.2)
            return missing()
        finally:
            probe.destroy_node()
            rclpy.shutdown(context=context)

    def stop(self, fqn: str, timeout: float = 40.0, signal_it: bool = True) -> int:
        """SIGINT one node and wait for it; returns its exit code (-9 if it had to be killed).

        A second SIGINT would interrupt the node's own shutdown, so ``signal_it``
        is False for a node that has been signalled already.
        """
        proc = self.procs[fqn]
        if signal_it and proc.poll() is None:
            proc.send_signal(signal.SIGINT)
        try:
            code = proc.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            # Nodes print every thread's stack on SIGUSR1: the log then says where it hung.
            proc.send_signal(signal.SIGUSR1)
            time.sleep(STACK_DUMP_WAIT_S)
            proc.kill()
            proc.wait()
            code = -9
        self._logs[fqn].close()  # type: ignore[attr-defined]
        return code

    def stop_all(self) -> dict[str, int]:
        """Stop every node still running, recorders last; returns exit codes.

        Publishers stopped before their recorder keep their readers alive while
        they shut down: a reliable writer whose reader vanished first can wait
        for acknowledgements long enough to be killed.
        """
        codes: dict[str, int] = {}
        keys = list(reversed(list(self.procs)))
        for batch in (
            [k for k in keys if "recorder" not in k],
            [k for k in keys if "recorder" in k],
        ):
            for key in batch:
                if self.procs[key].poll() is None:
                    self.procs[key].send_signal(signal.SIGINT)
            codes.update({k: self.stop(k, signal_it=False) for k in batch})
        return codes
