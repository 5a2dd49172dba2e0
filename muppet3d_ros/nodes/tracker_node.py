"""Per-camera SORT tracker node: ``detections`` in, ``tracks`` out (same type, same header).

Run one per camera namespace::

    tracker_node --ros-args -r __ns:=/cam0 --params-file config/tracker.yaml

Topics (relative, so they live under the namespace):
    ``detections`` (sub, ``muppet3d_ros/Detection2DArray``): the pose node's output.
    ``tracks`` (pub, ``muppet3d_ros/Detection2DArray``): the same detections,
    ``track_id``/``track_confirmed`` filled, header copied from the input.

or one node for several cameras (``-p "cameras:=[cam0, cam1]"``: topics
``/<cam>/detections`` -> ``/<cam>/tracks``, one SORT per camera).

Parameters: ``cameras``, ``max_age``, ``min_hits``, ``iou_threshold``, ``emit_tentative``
(changeable at run time; live tracks are kept), ``skeleton`` (a shipped skeleton's
name or a skeleton YAML path; detections are reordered from the names they carry
to it, and a message whose names are not its keypoints is rejected and counted),
``input_reliability``, ``output_reliability`` and ``queue_depth`` (start-up only).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, replace
from typing import Any

from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import Header

from muppet3d_ros.msg import Detection2DArray

from ..core.config_docs import flat_docs
from ..core.detections import Detections
from ..core.sort import CameraTracker, SortConfig
from ..messages import detections_from_msg, in_skeleton_order
from .diagnostics import Diagnostics
from .keypoint_order import KeypointOrderCheck
from .lifecycle import StartupError, run
from .local_link import LocalLink, deliver
from .params import served_cameras, skeleton_param
from .qos import QOS_OVERRIDES, qos_from_params
from .topics import subscribe

LOG_THROTTLE_S = 5.0


class TrackerNode(Node):
    """Thin adapter around :class:`CameraTracker`: parameters, QoS, messages, counters."""

    def __init__(self, **node_options: Any) -> None:
        # node_options (namespace, cli_args, ...) place the node in a shared process.
        super().__init__("tracker_node", **node_options)
        defaults = SortConfig()
        docs = flat_docs(defaults)
        for name, value in asdict(defaults).items():
            # One descriptor each: rclpy records the parameter's type in it.
            live = ParameterDescriptor(description=f"SORT: {docs[name]} (settable at run time)")
            self.declare_parameter(name, value, live)
        depth = self.declare_parameter(
            "queue_depth",
            10,
            ParameterDescriptor(
                description="subscription and publisher queue depth", read_only=True
            ),
        ).value
        if depth < 1:
            raise StartupError(
                f"parameter queue_depth={depth} must be >= 1; e.g. -p queue_depth:=10"
            )
        try:
            config = self._config_from(self._parameters_by_name(), defaults)
        except ValueError as exc:
            raise StartupError(f"tracker parameters: {exc}") from exc
        own = served_cameras(self)
        self.skeleton = skeleton_param(self)
        self.trackers = {cam: CameraTracker(config, self.skeleton) for cam in own}
        self.diagnostics = Diagnostics(self)
        self.keypoint_check = KeypointOrderCheck(self, self.diagnostics, self.skeleton)
        in_qos = qos_from_params(self, "input", "reliable", depth)
        out_qos = qos_from_params(self, "output", "reliable", depth)
        self.publishers_by_camera = {}
        self.subscriptions_by_camera = {}
        self._sinks: dict[str, Callable[[Detections, Header], None]] = {}
        for cam in own:
            prefix = f"/{cam}/" if cam else ""
            self.publishers_by_camera[cam] = self.create_publisher(
                Detection2DArray,
                f"{prefix}tracks",
                out_qos,
                qos_overriding_options=QOS_OVERRIDES,
            )
            self.subscriptions_by_camera[cam] = subscribe(
                self,
                Detection2DArray,
                f"{prefix}detections",
                lambda msg, cam=cam: self._on_detections(cam, msg),
                in_qos,
                "Set input_reliability to match the publisher (best_effort accepts both).",
                self.diagnostics,
            )
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.get_logger().info(
            ", ".join(
                f"tracking {self.subscriptions_by_camera[c].topic_name} -> "
                f"{self.publishers_by_camera[c].topic_name}"
                for c in own
            )
            + f"; SORT {self._describe(config)}, queue_depth={depth}"
        )

    @property
    def tracker(self) -> CameraTracker:
        """The tracker of a node serving one camera."""
        return next(iter(self.trackers.values()))

    def take_local_input(self, camera: str = "") -> Callable[[Detections, Header], None]:
        """A callable that hands ``camera``'s detections to this node inside the process.

        The DDS subscription of that camera is removed, so nothing arrives twice;
        the callable may be called from any thread (the work runs on this node's executor).
        """
        sub = self.subscriptions_by_camera.pop(camera)
        link = LocalLink(self, sub, lambda item: self._on_local(camera, *item), self.diagnostics)
        return lambda det, header: link.send((det, header))

    def _on_local(self, camera: str, det: Detections, header: Header) -> None:
        det, mismatch = in_skeleton_order(det, self.skeleton)
        self.keypoint_check.check(camera, [mismatch] if mismatch else [])
        self._track(camera, det, header)

    def hand_over(self, camera: str, sink: Callable[[Detections, Header], None]) -> None:
        """Give ``camera``'s tracks to ``sink`` in this process (and DDS while others listen)."""
        self._sinks[camera] = sink

    def _parameters_by_name(self) -> dict[str, object]:
        names = asdict(SortConfig()).keys()
        return {name: self.get_parameter(name).value for name in names}

    @staticmethod
    def _config_from(values: dict[str, object], base: SortConfig) -> SortConfig:
        """A validated config: ``base`` with ``values`` applied (ValueError names the field)."""
        return replace(base, **values)

    @staticmethod
    def _describe(config: SortConfig) -> str:
        return " ".join(f"{k}={v}" for k, v in asdict(config).items())

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        fields = asdict(SortConfig()).keys()
        changes = {p.name: p.value for p in params if p.name in fields}
        if not changes:
            return SetParametersResult(successful=True)
        try:
            config = self._config_from(changes, self.tracker.config)
        except (ValueError, TypeError) as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        for tracker in self.trackers.values():
            tracker.config = config
        self.get_logger().info(f"SORT settings changed: {self._describe(config)}")
        return SetParametersResult(successful=True)

    def _on_detections(self, camera: str, msg: Detection2DArray) -> None:
        try:
            det, rejections = detections_from_msg(msg, self.skeleton)
        except Exception as exc:  # a message must never take the node down
            self.diagnostics.count("rejected/message")
            self.get_logger().error(
                f"message on {self.subscriptions_by_camera[camera].topic_name} could not be "
                f"read: {exc!r}",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
            return
        problems = self.keypoint_check.check(camera, rejections)
        if problems:
            self.diagnostics.count("rejected/structure", len(problems))
            self.get_logger().error(
                "; ".join(map(str, problems)), throttle_duration_sec=LOG_THROTTLE_S
            )
        self._track(camera, det, msg.header)

    def _track(self, camera: str, det: Detections, header: Header) -> None:
        start = time.perf_counter()
        diag = self.diagnostics
        diag.tick("frames")
        tracker = self.trackers[camera]
        try:
            step = tracker.step(det)
        except Exception as exc:  # a frame must never take the node down
            diag.count("rejected/message")
            self.get_logger().error(
                f"camera {det.camera!r} stamp {det.stamp_ns} could not be tracked: {exc!r}",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
            return
        if step.duplicate:
            diag.count("dropped/duplicate_stamp")
            self.get_logger().warning(
                f"dropped a message with the same stamp ({det.stamp_ns} ns) as the previous one "
                "(a publisher sending a frame twice?)",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
            return
        if step.reset:
            diag.count("resets/stamp_backwards")
            self.get_logger().info(
                f"stamp went back to {det.stamp_ns} ns (bag restarted or looped): tracker reset"
            )
        for rejection in step.rejected:
            diag.count(f"rejected/{rejection.field}")
        if step.rejected:
            self.get_logger().error(
                f"camera {det.camera!r} stamp {det.stamp_ns}: {len(step.rejected)} detection(s) "
                "rejected: " + "; ".join(str(r) for r in step.rejected),
                throttle_duration_sec=LOG_THROTTLE_S,
            )
        tracks = step.tracks
        if tracks is None:
            return
        deliver(self.publishers_by_camera[camera], tracks, header, self._sinks.get(camera))
        diag.count("tracks_published", len(tracks))
        diag.set("live_tracks", sum(t.sort.num_tracks for t in self.trackers.values()))
        diag.latency("update", time.perf_counter() - start)


def main(args: list[str] | None = None) -> int:
    """Console-script entry point."""
    return run(TrackerNode, args)
