"""graph_node: pose, tracker and fusion nodes (and, for replay, player and recorder) in one process.

As a ROS 2 component container would, it runs the same node classes as the
separate executables, named and namespaced as they are (``/pose_node``,
``/<cam>/tracker_node``, ``/fusion_node``), with the same parameter files
(``config/pose.yaml``, ``tracker.yaml``, ``fusion.yaml``). Everything they
publish stays on DDS for other processes, but between them the numpy results
are handed over in memory (:class:`~muppet3d_ros.nodes.local_link.LocalLink`):
no message conversion, serialisation or second interpreter per hop. A topic
between two of them is still published whenever another process subscribes
to it (a recorder of ``/<cam>/detections``).

    graph_node --ros-args -p "cameras:=[cam0, cam1, cam2, cam3]" -p calibration:=rig.toml
    graph_node --ros-args -p bag:=bags/sample/bag -p paced:=true -p record:=/tmp/out

Parameters (its own; the nodes inside read theirs from their files, and from
``params_file``, a parameters YAML with keys ``/fusion_node``,
``/cam0/tracker_node``, ...: the process's own ``-p`` arguments are not passed
on, as a ``-p cameras:=...`` meant for this node would reach every tracker;
its ``use_sim_time`` and its remap rules are, as a launch file means them for
the whole graph: with ``use_sim_time`` the player publishes the recording's
``/clock`` and every other node follows it, and ``-r /muppet3d/poses:=/lab/poses``
moves the fusion's output and what the paced player listens to alike):
``cameras``, ``calibration``, ``skeleton`` (given to every node it starts; default
``config/graph.yaml``'s), ``compressed``, ``params_file``, ``pose``
(false: no pose node, the trackers take ``/<cam>/detections`` from DDS, and a
replayed bag plays its recorded detections); replay
``bag``, ``rate``, ``paced``, ``max_in_flight``, ``exit_after_bag``,
``drain_s``; ``record`` (output bag) with ``record_topics``; ``follower``
(start the example ``pose_follower``).
"""

from __future__ import annotations

import sys
import time
from typing import Any

from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.parameter import Parameter

from ..live.graph import NodeSpec, load_graph_config, node_specs, player_spec
from .bag_player import BagPlayer
from .bag_recorder import BagRecorder
from .fusion_node import FusionNode
from .lifecycle import StartupError, run
from .pose_follower import PoseFollower
from .pose_node import PoseNode
from .tracker_node import TrackerNode

GIL_SWITCH_INTERVAL_S = 0.0005

NODE_CLASSES: dict[str, type[Node]] = {
    "pose_node": PoseNode,
    "tracker_node": TrackerNode,
    "fusion_node": FusionNode,
    "pose_follower": PoseFollower,
    "bag_recorder": BagRecorder,
    "bag_player": BagPlayer,
}


class GraphNode(Node):
    """Builds and wires the graph's nodes; ends the process after a replay when asked to."""

    def __init__(self, argv: list[str] | None = None, **node_options: Any) -> None:
        super().__init__("graph_node", **node_options)
        self.remaps = forwarded_remaps(sys.argv if argv is None else argv)
        self.sim_time = bool(self.get_parameter("use_sim_time").value)
        graph = load_graph_config()
        declare = self.declare_parameter
        self.cameras = [c for c in declare("cameras", list(graph["cameras"])).value if c]
        self.calibration = declare("calibration", graph.get("calibration", "")).value
        self.skeleton = declare("skeleton", graph.get("skeleton", "pigeon")).value
        self.compressed = bool(declare("compressed", True).value)
        self.bag = declare("bag", "").value
        self.rate = float(declare("rate", 1.0).value)
        self.paced = bool(declare("paced", True).value)
        self.max_in_flight = int(declare("max_in_flight", 2).value)
        self.exit_after_bag = bool(declare("exit_after_bag", True).value)
        self.drain_s = float(declare("drain_s", 1.0).value)
        self.record = declare("record", "").value
        self.record_topics = declare("record_topics", Parameter.Type.STRING_ARRAY).value
        self.follower = bool(declare("follower", False).value)
        self.params_file = declare("params_file", "").value
        self.pose = bool(declare("pose", True).value)
        if not self.cameras:
            raise StartupError('parameter cameras is empty; e.g. -p "cameras:=[cam0, cam1]"')
        self.nodes: list[Node] = []
        self._bag_done: int | None = None
        self._fused_at = (0, time.monotonic())
        # Steady: with use_sim_time the recording's clock stops with the bag.
        self._timer = self.create_timer(
            0.2, self._check_done, clock=Clock(clock_type=ClockType.STEADY_TIME)
        )

    def build(self) -> list[Node]:
        """Every node of the graph, wired; this node first, player last."""
        skeleton = {"skeleton": self.skeleton}
        specs = node_specs(
            cameras=self.cameras,
            calibration=self.calibration,
            compressed=self.compressed,
            batch_pose=True,
            paced=bool(self.bag) and self.paced,
        )
        for spec in specs:  # pose, tracker and fusion nodes: each reads keypoints
            spec.params.update(skeleton)
        if not self.pose:
            specs = [s for s in specs if s.executable != "pose_node"]
        if self.follower:
            specs.append(NodeSpec("pose_follower", "pose_follower", params=skeleton))
        if self.record:
            params: dict[str, object] = {"output": self.record}
            if self.record_topics:
                params["topics"] = list(self.record_topics)
            specs.append(NodeSpec("bag_recorder", "bag_recorder", params=params))
        if self.bag:
            specs.append(
                player_spec(
                    self.bag,
                    specs,
                    self.cameras,
                    self.compressed,
                    detections=not self.pose,
                    rate=self.rate,
                    paced=self.paced,
                    max_in_flight=self.max_in_flight,
                    publish_clock=self.sim_time,
                )
            )
        for spec in specs:
            if spec.executable != "bag_player":  # the player keeps wall time: it is the clock
                spec.params["use_sim_time"] = self.sim_time
        extra = ["--params-file", self.params_file] if self.params_file else []
        built = {
            s.fqn: NODE_CLASSES[s.executable](
                cli_args=[*s.ros_args(), *self.remaps, *extra], use_global_arguments=False
            )
            for s in specs
        }
        self.nodes = list(built.values())
        pose = built.get("/pose_node")
        fusion = built["/fusion_node"]
        for cam in self.cameras:
            tracker = built[f"/{cam}/tracker_node"]
            if pose is not None:
                pose.hand_over(cam, tracker.take_local_input())
            tracker.hand_over("", fusion.take_local_input(cam))
        if pose is not None:
            pose.hand_over_shed(fusion.take_local_shed())
        self.fusion = fusion
        if "/bag_player" in built:
            built["/bag_player"].finished = self._on_bag_done
        self.get_logger().info(
            f"{len(self.nodes)} nodes in this process: {sorted(built)}; in-memory hand-over "
            "pose -> tracker -> fusion"
        )
        return [self, *self.nodes]

    def _on_bag_done(self, code: int) -> None:
        self.get_logger().info(f"bag finished (player exit {code})")
        self._bag_done = code

    def _check_done(self) -> None:
        """After the bag: leave once the fusion has published nothing for ``drain_s``."""
        if self._bag_done is None or not self.exit_after_bag:
            return
        fused = self.fusion.diagnostics.counters["frame_sets"]
        if fused != self._fused_at[0]:
            self._fused_at = (fused, time.monotonic())
        elif time.monotonic() - self._fused_at[1] >= self.drain_s:
            self.get_logger().info(f"graph drained after the bag: {fused} frame sets fused")
            raise SystemExit(self._bag_done)


def forwarded_remaps(argv: list[str]) -> list[str]:
    """The remap rules among the process's ``--ros-args``, as arguments for the nodes
    inside; rules for the node's name and namespace (``__node``, ``__ns``) stay this
    node's."""
    out: list[str] = []
    ros = False
    for arg, value in zip(argv, [*argv[1:], ""], strict=True):
        if arg in ("--ros-args", "--"):
            ros = arg == "--ros-args"
        elif ros and arg in ("-r", "--remap") and value:
            source = value.split(":=", 1)[0].rsplit(":", 1)[-1]
            if source not in ("__node", "__name", "__ns"):
                out += ["-r", value]
    return out


def main(args: list[str] | None = None) -> int:
    """Console-script entry point."""
    # The model's thread hands the GIL back and forth between torch operators
    # while the executor thread runs trackers and fusion; at Python's default
    # 5 ms switch interval it waits up to that long at every hand-back.
    sys.setswitchinterval(GIL_SWITCH_INTERVAL_S)
    return run(lambda: GraphNode(args).build(), args)
