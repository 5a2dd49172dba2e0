"""Fusion node: every camera's ``tracks`` in, 3D poses with global identities out.

Run once for the rig::

    fusion_node --ros-args --params-file config/fusion.yaml -p calibration:=rig.yaml

Topics (relative, so the node can live in a namespace):
    ``<cam>/tracks`` (sub, ``muppet3d_ros/Detection2DArray``), one per camera.
    ``muppet3d/calibration`` (sub, latched ``RigCalibration``): used only when the
    ``calibration`` parameter is empty; nothing is fused before it arrives. A
    different calibration later (a bag of another recording) replaces it, and the
    identities restart from the next frame set (IDs keep counting up).
    ``<cam>/camera_info`` (sub, ``sensor_msgs/CameraInfo``): only for cameras the
    calibration file gives no ``K``; nothing is fused before every such camera's arrives.
    ``muppet3d/poses`` (pub, ``AnimalPose3DArray``): header stamp = frame-set stamp.
    ``muppet3d/predicted`` (pub, ``PredictedPose3DArray``, depth 1): every identity of
    the newest frame set predicted by its filter to the publish time plus
    ``prediction.horizon_s``, at ``prediction.rate_hz`` whatever the cameras' rate
    (0: not published). The stamps must be on the node's clock (``use_sim_time``
    with a bag's ``/clock``): a prediction to a far-off "now" has nothing left.
    ``muppet3d/identities`` (pub, latched ``IdentityTable``): whenever the table changes.
    ``muppet3d/markers`` (pub, ``visualization_msgs/MarkerArray``).
    ``/tf_static`` (pub, latched ``tf2_msgs/TFMessage``): ``<world_frame> ->
    <cam>_optical_frame`` of every fused camera, whenever the rig is set
    (``publish_tf``: false leaves it to another broadcaster).

Parameters: ``cameras``, ``calibration``, ``calibration_unit_scale``, ``world_frame``,
``skeleton`` (a shipped skeleton's name or a skeleton YAML path; tracks are reordered
from the names they carry to it, the poses carry its names and the markers its
edges), ``mode`` (overrides ``algorithm.identity.mode`` when set), ``publish_tf``,
``sync.*`` (see :class:`~muppet3d_ros.core.sync.FrameSynchronizer`), ``prediction.*``,
``marker_lifetime_s``,
``tracks_reliability``, ``queue_depth`` and ``algorithm.*`` (every field of
:class:`~muppet3d_ros.core.fusion.FusionConfig`, e.g. ``algorithm.smoothing.accel_std``;
``algorithm.world.up`` and ``algorithm.world.floor_m`` give the world frame's up axis
and floor where the calibration does not: empty and NaN leave them to be estimated).

Diagnostics: besides the counters, a status ``keypoints`` (ERROR while a camera's
tracks carry names that are not the skeleton's) and ``cameras`` (WARN naming each
camera the fusion flags as inconsistent with the others, with its error and reason).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

from diagnostic_msgs.msg import DiagnosticStatus
from rcl_interfaces.msg import ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from sensor_msgs.msg import CameraInfo
from std_msgs.msg import Header
from tf2_msgs.msg import TFMessage
from visualization_msgs.msg import MarkerArray

from muppet3d_ros.msg import (
    AnimalPose3DArray,
    Detection2DArray,
    IdentityTable,
    PredictedPose3DArray,
    RigCalibration,
)

from ..core.calibration import (
    CalibrationError,
    PartialCalibration,
    load_partial_calibration,
    rig_from_camera_infos,
)
from ..core.calibration_health import calibration_problems
from ..core.camera import Rig
from ..core.config_docs import flat_docs, flat_fields
from ..core.detections import Detections
from ..core.fusion import Fusion, FusionConfig, FusionOutput, fixed_once_running
from ..core.input_clock import InputClock
from ..core.predict import MotionConfig, MotionPredictor, body_keypoints
from ..core.sync import SYNC_DEFAULTS, FrameSet, sync_docs, synchronizer
from ..messages import detections_from_msg, in_skeleton_order, stamp_to_ns
from .diagnostics import Diagnostics
from .fusion_msgs import identity_table_to_msg, markers_to_msg, poses_to_msg, predicted_to_msg
from .keypoint_order import KeypointOrderCheck
from .lifecycle import StartupError, run
from .local_link import LocalLink
from .params import skeleton_param
from .qos import QOS_OVERRIDES, latched_qos, qos_from_params
from .tf import rig_transforms
from .topics import FRAMES_SHED_TOPIC, subscribe

LOG_THROTTLE_S = 5.0
# Period of the warning that no calibration has come yet (s).
NO_CALIBRATION_WARN_S = 5.0
# How often the graph is scanned for tracks topics of cameras this node does not fuse.
UNKNOWN_TOPICS_PERIOD_S = 2.0
STATE_NAMES = {0: "tentative", 1: "confirmed", 2: "coasting"}


def _same_type(value: Any, default: Any) -> bool:
    """A value fit for a parameter of ``default``'s type (an integer for a float too).

    A list default (``algorithm.world.up``) takes any list of numbers, the empty one too.
    """
    if isinstance(default, bool) or isinstance(value, bool):
        return isinstance(value, bool) and isinstance(default, bool)
    if isinstance(default, float):
        return isinstance(value, (int, float))
    if isinstance(default, (list, tuple)):
        return value is None or (
            isinstance(value, (list, tuple))
            and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value)
        )
    return isinstance(value, type(default))


# Ranges of the run-time settable numbers that no config class checks on
# construction (triangulate() checks some only when called: a frame set too late).
RUNTIME_RANGES: dict[str, tuple[float, float]] = {
    "confirm_frames": (1, float("inf")),
    "triangulation.min_views": (2, float("inf")),
    "triangulation.reproj_gate_px": (0, float("inf")),
    "triangulation.gate_reference_width": (0, float("inf")),
    "triangulation.min_confidence": (0, 1),
    "triangulation.weight_floor": (0, 1),
}


def _refused(reason: str) -> SetParametersResult:
    return SetParametersResult(successful=False, reason=reason)


class FusionNode(Node):
    """Thin adapter around :class:`FrameSynchronizer` and :class:`Fusion`."""

    def __init__(self, **node_options: Any) -> None:
        # node_options (namespace, cli_args, ...) place the node in a shared process.
        super().__init__("fusion_node", **node_options)
        p = self._param
        self.cameras: list[str] = list(p("cameras", [""], "camera names; topics <cam>/tracks"))
        self.cameras = [c for c in self.cameras if c]
        if not self.cameras:
            raise StartupError(
                "parameter cameras is empty; list the rig's cameras, "
                'e.g. -p "cameras:=[cam0, cam1, cam2, cam3]"'
            )
        calibration = p("calibration", "", "rig calibration file; empty: the latched topic")
        unit_scale = float(
            p("calibration_unit_scale", 0.0, "metres per unit of the file; 0: the file's own")
        )
        self._unit_scale = unit_scale if unit_scale > 0 else None
        self.world_frame = p("world_frame", "world", "frame of the published poses")
        poll_period_s = float(p("sync.poll_period_s", 0.010, "deadline check period (s)"))
        self.marker_lifetime_s = float(
            p("marker_lifetime_s", 0.5, "marker lifetime (s)", read_only=False)
        )
        publish_tf = bool(p("publish_tf", True, "cameras' frames on /tf_static"))
        self.skeleton = skeleton_param(self)
        depth = int(p("queue_depth", 10, "subscription queue depth per camera"))
        sync = self._declare_algorithm()

        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.diagnostics = Diagnostics(self, task="fusion")
        self.diagnostics.refresh_with(self._report_sync_figures)
        self.diagnostics.task("calibration", DiagnosticStatus.ERROR, "no rig calibration yet")
        self.keypoint_check = KeypointOrderCheck(self, self.diagnostics, self.skeleton)
        self._flagged: set[str] = set()
        # camera -> (image size seen, calibrated size) while they differ
        self._size_mismatch: dict[str, tuple[tuple[int, int], tuple[int, int]]] = {}
        self._world: Any = None
        self.fusion: Fusion | None = None
        self._calibration_msg: RigCalibration | None = None
        self._last_log: dict[str, float] = {}
        self._identity_keys: set[str] = set()
        self._create_outputs(publish_tf)
        self._partial: PartialCalibration | None = None
        self._infos: dict[str, CameraInfo] = {}
        self.info_subs: dict[str, Any] = {}
        if calibration:
            self._load_file(calibration)
        else:
            self.calibration_sub = subscribe(
                self,
                RigCalibration,
                "muppet3d/calibration",
                self._on_calibration,
                latched_qos(),
                "Publish the calibration reliable and transient_local (latched).",
            )
            self.get_logger().info(
                f"waiting for the rig calibration on {self.calibration_sub.topic_name}"
            )
        self._create_inputs(depth, poll_period_s)
        self._setup_prediction()
        self.get_logger().info(
            f"fusing {self.tracks_topics} -> {self.poses_pub.topic_name}; "
            f"mode={self.config.identity.mode}, sync {sync}"
        )

    def _declare_algorithm(self) -> dict[str, Any]:
        """Declare the ``mode``, ``sync.*`` and ``algorithm.*`` parameters and build the
        fusion's configuration and synchroniser from them; the sync parameters back."""
        p = self._param
        mode = p("mode", "", "identity mode: reassociate, cluster_once, paper; empty: algorithm's")
        texts = sync_docs()
        sync = {k: p(f"sync.{k}", v, texts[k]) for k, v in SYNC_DEFAULTS.items()}
        defaults = flat_fields(FusionConfig())
        docs = flat_docs(FusionConfig())
        algorithm = {
            name: self._coerce(
                p(f"algorithm.{name}", value, docs[name], fixed_once_running(name)), value
            )
            for name, value in defaults.items()
        }
        self._defaults = defaults
        if mode:
            algorithm["identity.mode"] = mode
        try:
            self.config = FusionConfig.from_dict(algorithm)
            self.sync = synchronizer(self.cameras, sync)
        except ValueError as exc:
            raise StartupError(f"fusion_node parameters: {exc}") from exc
        return sync

    def _create_outputs(self, publish_tf: bool) -> None:
        self.poses_pub = self.create_publisher(
            AnimalPose3DArray, "muppet3d/poses", 10, qos_overriding_options=QOS_OVERRIDES
        )
        self.markers_pub = self.create_publisher(
            MarkerArray, "muppet3d/markers", 10, qos_overriding_options=QOS_OVERRIDES
        )
        self.table_pub = self.create_publisher(IdentityTable, "muppet3d/identities", latched_qos())
        # tf2's static broadcaster QoS: reliable, transient local, depth 1.
        self.tf_pub = self.create_publisher(TFMessage, "/tf_static", latched_qos())
        if not publish_tf:
            self.destroy_publisher(self.tf_pub)
            self.tf_pub = None

    def _create_inputs(self, depth: int, poll_period_s: float) -> None:
        """The cameras' tracks, the shed captures, and the timers that poll and check them."""
        qos = qos_from_params(self, "tracks", "reliable", depth)
        self.subs = [
            subscribe(
                self,
                Detection2DArray,
                f"{cam}/tracks",
                lambda msg, waited, cam=cam: self._on_tracks(cam, msg, waited),
                qos,
                "Set tracks_reliability to match the trackers (best_effort accepts both).",
                self.diagnostics,
                waited=True,
            )
            for cam in self.cameras
        ]
        self.tracks_topics = [sub.topic_name for sub in self.subs]
        # Captures the pose model shed (whole frame sets): counted into the next poses.
        self._shed_since_publish = 0
        self._newest_emitted_ns = -1
        self.shed_sub = subscribe(
            self, Header, FRAMES_SHED_TOPIC, self._on_frames_shed, qos, "", self.diagnostics
        )
        self.timer = self.create_timer(poll_period_s, self._on_timer)
        self.input_clock = InputClock(round(poll_period_s * 1e9))
        self._started = time.monotonic()
        self.calibration_timer = self.create_timer(NO_CALIBRATION_WARN_S, self._warn_no_calibration)
        self._unknown_topics: set[str] = set()
        self.graph_timer = self.create_timer(UNKNOWN_TOPICS_PERIOD_S, self._check_unknown_tracks)

    # ------------------------------------------------------------- set-up

    def _param(self, name: str, default: Any, description: str, read_only: bool = True) -> Any:
        # Dynamic typing lets a YAML 30 stand for 30.0; _coerce restores the type, and
        # _on_set_parameters refuses a value of another type at run time.
        if read_only:
            description += " (read-only: set at start-up)"
        desc = ParameterDescriptor(
            description=description, dynamic_typing=True, read_only=read_only
        )
        return self.declare_parameter(name, default, desc).value

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        """Validate run-time changes (read-only ones rclpy refuses first) and apply them."""
        algorithm = flat_fields(self.config)
        lifetime = self.marker_lifetime_s
        for param in params:
            value = param.value
            if param.name == "marker_lifetime_s":
                if not _same_type(value, 0.0) or not value > 0:
                    return _refused(f"marker_lifetime_s={value!r}: expected seconds > 0")
                lifetime = float(value)
                continue
            name = param.name.removeprefix("algorithm.")
            if name not in self._defaults:
                continue  # not one of ours (use_sim_time and the like)
            default = self._defaults[name]
            if not _same_type(value, default):
                return _refused(
                    f"{param.name}={value!r} is a {type(value).__name__}; expected a "
                    f"{type(default).__name__} like the default {default!r}"
                )
            lo, hi = RUNTIME_RANGES.get(name, (-float("inf"), float("inf")))
            if not lo <= value <= hi:
                return _refused(f"{param.name}={value!r} is outside [{lo}, {hi}]")
            algorithm[name] = self._coerce(value, default)
        try:
            config = FusionConfig.from_dict(algorithm)
        except ValueError as exc:
            return _refused(str(exc))
        if self.fusion is not None:
            try:
                self.fusion.reconfigure(config)
            except ValueError as exc:
                return _refused(str(exc))
        self.config, self.marker_lifetime_s = config, lifetime
        self.get_logger().info(f"parameters set: {[(p.name, p.value) for p in params]}")
        return SetParametersResult(successful=True)

    @staticmethod
    def _coerce(value: Any, default: Any) -> Any:
        if isinstance(default, bool) or default is None:
            return value
        if isinstance(default, float) and isinstance(value, int):
            return float(value)
        if isinstance(default, (list, tuple)):
            # An empty list in a parameter file arrives unset (None); numbers as floats.
            return type(default)(float(v) for v in value or ())
        return value

    def _own_cameras(self, rig: Rig, source: str) -> Rig:
        """The fused cameras of ``rig``, in ``cameras`` order; all must be there."""
        missing = [c for c in self.cameras if c not in rig.names]
        if missing:
            raise CalibrationError(
                f"{source}: cameras {missing} are not in the calibration (it has {rig.names}); "
                "fix the cameras parameter or the calibration"
            )
        return rig.subset(self.cameras)

    def _set_rig(self, rig: Rig, source: str) -> None:
        self.rig = self._own_cameras(rig, source)
        self.fusion = Fusion(self.rig, self.config, skeleton=self.skeleton)
        self.get_logger().info(f"rig calibration from {source}: {self.rig.names}")
        self._report_world(self.fusion.world)
        self.diagnostics.task("calibration", DiagnosticStatus.OK, f"from {source}")
        self._check_plausible(source)
        self._publish_tf()

    def _publish_tf(self) -> None:
        """The fused cameras' optical frames, so RViz and Foxglove can place them."""
        if self.tf_pub is not None:
            self.tf_pub.publish(rig_transforms(self.rig, self.get_clock().now().to_msg()))

    def _check_plausible(self, source: str) -> None:
        """Warn of a calibration that looks like a wrong unit, naming what would fix it."""
        from_file = source.startswith("file ")
        fixes = {
            "unit": "set -p calibration_unit_scale:=<metres per file unit> (1.0: metres, "
            "0.001: millimetres)"
            if from_file
            else "fix the units of the calibration's publisher (metres)",
            "intrinsics": "check K and the image size in the file given by -p calibration"
            if from_file
            else "check the publisher's intrinsics",
        }
        logger = self.get_logger()
        for problem in calibration_problems(self.rig):
            self.diagnostics.count(f"calibration/implausible_{problem.kind}")
            say = logger.error if problem.severity == "error" else logger.warning
            fix = f"; {fixes[problem.kind]}" if problem.kind in fixes else ""
            say(f"calibration from {source}: {problem.text}{fix}")

    def _warn_no_calibration(self) -> None:
        """Say every few seconds, until there is a rig, why nothing is fused and what to pass."""
        if self.fusion is not None:
            self.destroy_timer(self.calibration_timer)
            return
        waited = time.monotonic() - self._started
        if self.info_subs:
            waiting = [
                f"{s.topic_name} ({self.count_publishers(s.topic_name)} publishers)"
                for cam, s in self.info_subs.items()
                if cam not in self._infos
            ]
            assert self._partial is not None
            self.get_logger().warning(
                f"no rig calibration after {waited:.0f} s, nothing is fused: waiting for "
                f"camera_info on {waiting}; start the camera drivers (calibrated), or add K "
                f"and dist of these cameras to {self._partial.source}"
            )
            return
        topic = self.calibration_sub.topic_name
        self.get_logger().warning(
            f"no rig calibration after {waited:.0f} s, nothing is fused: pass -p "
            "calibration:=<rig.yaml | Anipose calibration.toml | 3D-POP sequence directory>, "
            f"or publish a latched muppet3d_ros/RigCalibration on {topic} (our bags carry "
            f"it; {self.count_publishers(topic)} publishers now)"
        )

    def _load_file(self, calibration: str) -> None:
        """Load the calibration file; cameras it gives no ``K`` wait for their ``camera_info``."""
        try:
            partial = load_partial_calibration(calibration, self._unit_scale)
            missing = [c for c in self.cameras if c not in partial.names]
            if missing:
                raise CalibrationError(
                    f"{calibration}: cameras {missing} are not in the calibration (it has "
                    f"{partial.names}); fix the cameras parameter or the calibration"
                )
            if not any(c in partial.poses for c in self.cameras):
                self._set_rig(partial.complete({}), f"file {calibration}")
                return
        except CalibrationError as exc:
            raise StartupError(f"parameter calibration: {exc}") from exc
        self._partial = partial
        # Drivers publish camera_info reliable or best effort; best effort takes both.
        qos = QoSProfile(depth=1, reliability=ReliabilityPolicy.BEST_EFFORT)
        for cam in (c for c in self.cameras if c in partial.poses):
            self.info_subs[cam] = subscribe(
                self,
                CameraInfo,
                f"{cam}/camera_info",
                lambda msg, cam=cam: self._on_camera_info(cam, msg),
                qos,
                "camera_info is read best effort, so any publisher QoS matches.",
            )
        self.get_logger().info(
            f"{calibration} gives no intrinsics (K) for {sorted(self.info_subs)}: waiting for "
            f"{[s.topic_name for s in self.info_subs.values()]}"
        )

    def _on_camera_info(self, cam: str, msg: CameraInfo) -> None:
        """Intrinsics of a pose-only camera; the rig is made once every such camera has its own."""
        assert self._partial is not None
        self._infos[cam] = msg
        if set(self.info_subs) - set(self._infos):
            return
        source = f"file {self._partial.source} + camera_info of {sorted(self.info_subs)}"
        try:
            rig = self._partial.complete(self._infos)
        except CalibrationError as exc:
            self.diagnostics.count("rejected/camera_info")
            self._warn("camera_info", f"camera_info unusable: {exc}; calibrate the camera driver")
            self._infos.pop(cam)
            return
        for sub in self.info_subs.values():
            self.destroy_subscription(sub)
        self.info_subs.clear()
        self._partial = None
        self._set_rig(rig, source)

    def _on_calibration(self, msg: RigCalibration) -> None:
        # A latched calibration comes again with every new publisher (a bag replayed
        # anew); only a different one changes anything.
        if msg == self._calibration_msg:
            return
        source = "topic " + self.calibration_sub.topic_name
        try:
            rig = rig_from_camera_infos(msg.cameras, world_frame=msg.header.frame_id or "world")
            if self.fusion is None:
                self._set_rig(rig, source)
            else:
                self._change_rig(rig, source)
        except CalibrationError as exc:
            self.diagnostics.count("rejected/calibration")
            self.get_logger().error(f"calibration message rejected: {exc}")
            return
        self._calibration_msg = msg

    def _change_rig(self, rig: Rig, source: str) -> None:
        """A new calibration while fusing (another recording's bag): identities restart."""
        assert self.fusion is not None
        self.rig = self._own_cameras(rig, source)  # raises before anything changes
        self.fusion.set_rig(self.rig)
        self._check_plausible(source)
        self._publish_tf()
        self.diagnostics.count("calibration_changes")
        self.get_logger().warning(
            f"new rig calibration from {source}: identities and filters restart (ids continue)"
        )
        self._publish_reset("new rig calibration")

    def _publish_reset(self, reason: str) -> None:
        """Say on the latched identity table that every identity ended."""
        assert self.fusion is not None
        self._newest_output = None  # nothing left to predict
        self.motion_predictor.reset()
        self.table_pub.publish(
            identity_table_to_msg(
                self.fusion.identity.table(),
                self._now_ns(),
                self.world_frame,
                self.cameras,
                [f"{reason}: all identities reset"],
            )
        )

    # --------------------------------------------------------- prediction

    def _setup_prediction(self) -> None:
        """The predicted stream: its own timer, so its rate is not the cameras'."""
        p = self._param
        rate_hz = float(p("prediction.rate_hz", 100.0, "predicted poses per second; 0: none"))
        self.prediction_horizon_s = float(
            p("prediction.horizon_s", 0.0, "predict this far past the publish time (s)")
        )
        if rate_hz < 0 or not abs(self.prediction_horizon_s) < 1.0:
            raise StartupError(
                f"prediction.rate_hz={rate_hz} must be >= 0 and prediction.horizon_s="
                f"{self.prediction_horizon_s} within (-1, 1) s (a display's latency)"
            )
        window_s = float(
            p("prediction.window_s", 0.2, "body motion fitted over this much recent history (s)")
        )
        if not window_s > 0:
            raise StartupError(f"prediction.window_s={window_s} must be > 0 (seconds)")
        self.prediction_max_load = float(
            p(
                "prediction.max_load",
                0.5,
                "largest share of a core the predicted stream may take; ticks beyond it are "
                "skipped, so the cameras' frame sets come first (1: no limit)",
            )
        )
        if not 0 < self.prediction_max_load <= 1:
            raise StartupError(f"prediction.max_load={self.prediction_max_load} must be in (0, 1]")
        self._next_prediction_s = 0.0
        self._newest_output: FusionOutput | None = None
        self.motion_predictor = MotionPredictor(
            body_keypoints(self.skeleton), MotionConfig(window_s=window_s)
        )
        self.predicted_pub = self.create_publisher(PredictedPose3DArray, "muppet3d/predicted", 1)
        if rate_hz > 0:
            self.prediction_timer = self.create_timer(1.0 / rate_hz, self._publish_prediction)

    def _publish_prediction(self) -> None:
        out = self._newest_output
        if out is None or out.motion is None or not self.predicted_pub.get_subscription_count():
            return  # a prediction costs a few ms: none for nobody
        if self.input_clock.behind(time.monotonic_ns()):
            # Input waits in the queue: the cameras' frame sets come first.
            self.diagnostics.count("predicted/deferred")
            return
        start = time.perf_counter()
        if start < self._next_prediction_s:
            self.diagnostics.count("predicted/skipped_for_load")
            return
        stamp_ns = self._now_ns() + round(self.prediction_horizon_s * 1e9)
        at = self.motion_predictor.predict(stamp_ns)
        if at is None:
            return
        self.predicted_pub.publish(
            predicted_to_msg(out, at, self.prediction_horizon_s, self.world_frame, self.skeleton)
        )
        self.diagnostics.tick("predicted")
        cost = time.perf_counter() - start
        self.diagnostics.latency("prediction", cost)
        # A prediction of many animals costs milliseconds in Python (10 birds: about 7 ms
        # on a 2-core machine): at 100 Hz it would take the core the frame sets need.
        self._next_prediction_s = start + cost / self.prediction_max_load

    # ------------------------------------------------------------ runtime

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    def _warn(self, key: str, text: str) -> None:
        now = time.monotonic()
        if now - self._last_log.get(key, -LOG_THROTTLE_S) >= LOG_THROTTLE_S:
            self._last_log[key] = now
            self.get_logger().warning(text)

    def take_local_input(self, cam: str) -> Callable[[Detections, Any], None]:
        """A callable that hands ``cam``'s tracks to this node inside the process.

        The DDS subscription of that camera is removed, so nothing arrives twice;
        the callable may be called from any thread (the work runs on this node's executor).
        """
        sub = self.subs[self.cameras.index(cam)]
        link = LocalLink(
            self, sub, lambda det, waited: self._on_local(cam, det, waited), self.diagnostics, True
        )
        return lambda det, header: link.send(det)

    def _on_local(self, cam: str, det: Detections, waited_ns: int) -> None:
        det, mismatch = in_skeleton_order(det, self.skeleton)
        self.keypoint_check.check(cam, [mismatch] if mismatch else [])
        self._on_view(cam, det, waited_ns)

    def take_local_shed(self) -> Callable[[Header], None]:
        """Like :meth:`take_local_input`, for the announcements of shed frame sets."""
        link = LocalLink(self, self.shed_sub, self._on_frames_shed, self.diagnostics)
        return link.send

    def _on_frames_shed(self, msg: Header) -> None:
        self.diagnostics.count("shed_frame_sets")
        if stamp_to_ns(msg.stamp) > self._newest_emitted_ns:
            self._shed_since_publish += 1

    def _on_tracks(self, cam: str, msg: Detection2DArray, waited_ns: int) -> None:
        det, rejections = detections_from_msg(msg, self.skeleton)
        for problem in self.keypoint_check.check(cam, rejections):
            self.diagnostics.count(f"rejected/{cam}/detection")
            self._warn(f"problem/{cam}", str(problem))
        self._on_view(cam, det, waited_ns)

    def _on_view(self, cam: str, det: Detections, waited_ns: int) -> None:
        """Synchronise and fuse one camera's tracks, which waited ``waited_ns`` in this
        node's queue (see :meth:`_sync_now_ns`)."""
        if det.camera != cam:
            self.diagnostics.count(f"renamed/{cam}/camera_name")
            self._warn(
                f"name/{cam}",
                f"message on {cam}/tracks says camera_name={det.camera!r}; using {cam!r} "
                "(the topic decides; fix the publisher's camera name)",
            )
            det.camera = cam
        if self.fusion is None:
            self.diagnostics.count("dropped/no_calibration")
            self._warn("nocal", "tracks arrive but no rig calibration yet: dropped")
            return
        self._check_image_size(cam, det.image_size)
        self.diagnostics.tick(f"received/{cam}")
        # Receive time minus stamp: the camera's and the upstream nodes' latency
        # together. It is reported, never used to judge a camera's clock.
        arrival_ns = self._now_ns() - waited_ns
        self.diagnostics.latency(f"age_at_receive/{cam}", (arrival_ns - det.stamp_ns) * 1e-9)
        # This node's own backlog, apart from upstream latency.
        self.diagnostics.latency("queue_wait", waited_ns * 1e-9)
        resets = self.sync.counters["resets"]
        self.input_clock.read(cam, arrival_ns, waited_ns, time.monotonic_ns())
        frame_sets = self.sync.push(det, self._sync_now_ns(), arrival_ns)
        if self.sync.counters["resets"] != resets:
            # The source restarted (a bag loop): identities and filters start afresh too.
            self.fusion.reset()
            self.get_logger().info("stamps jumped back: synchroniser and fusion reset")
            self._publish_reset("stamps jumped back")
        self._publish(frame_sets)

    def _check_image_size(self, cam: str, size: tuple[int, int]) -> None:
        """Count, warn about once per change and report images not of the calibrated size.

        Pixels of a binned, cropped or rescaled image triangulate wrong, and only the
        camera's side can fix that, so the views are still fused, loudly.
        """
        seen = (int(size[0]), int(size[1]))
        calibrated = (self.rig[cam].width, self.rig[cam].height)
        mismatch = None if seen in ((0, 0), calibrated) else (seen, calibrated)
        if mismatch is not None:
            self.diagnostics.count(f"image_size_mismatch/{cam}")
        if self._size_mismatch.get(cam) == mismatch:
            return
        if mismatch is None:
            del self._size_mismatch[cam]
            self.get_logger().info(f"{cam} images are {seen[0]}x{seen[1]} again, as calibrated")
        else:
            self._size_mismatch[cam] = mismatch
            self.get_logger().warning(f"{self._size_text(cam)}; fusing them anyway")
        if self._size_mismatch:
            text = "; ".join(self._size_text(c) for c in sorted(self._size_mismatch))
            self.diagnostics.task("image_size", DiagnosticStatus.WARN, text)
        else:
            self.diagnostics.task("image_size", DiagnosticStatus.OK, "as calibrated")

    def _size_text(self, cam: str) -> str:
        (w, h), (cw, ch) = self._size_mismatch[cam]
        return (
            f"{cam} images are {w}x{h} but calibrated at {cw}x{ch}: their pixels triangulate "
            "wrong; publish images of the calibrated size (no binning or roi) or recalibrate"
        )

    def _on_timer(self) -> None:
        self.input_clock.tick(time.monotonic_ns())
        if self.fusion is not None:
            self._publish(self.sync.poll(self._sync_now_ns()))
        self._report_sync()

    def _sync_now_ns(self) -> int:
        """The synchroniser's clock: when the input arrived, not when this node got to
        it (see :mod:`muppet3d_ros.core.input_clock`)."""
        return self.input_clock.now_ns(self._now_ns(), time.monotonic_ns())

    def _publish(self, frame_sets: list[FrameSet]) -> None:
        assert self.fusion is not None
        for fs in frame_sets:
            start = time.perf_counter()
            out = self.fusion.step(fs)
            self.diagnostics.latency("fusion_step", time.perf_counter() - start)
            self.diagnostics.latency("age_at_publish", (self._now_ns() - fs.stamp_ns) * 1e-9)
            for problem in out.problems:
                self.diagnostics.count("fusion/problems")
                self._warn("fusion", problem)
            msg = poses_to_msg(out, self.world_frame, list(fs.views), self.skeleton)
            msg.frame_sets_shed = self._shed_since_publish
            self._shed_since_publish = 0
            self._newest_emitted_ns = max(self._newest_emitted_ns, fs.stamp_ns)
            self.poses_pub.publish(msg)
            self._newest_output = out
            # Learning the motion costs more than the fusion step: only for a listener.
            if out.motion is not None and self.predicted_pub.get_subscription_count():
                self.motion_predictor.update(out.motion, out.world.up)
            if self.markers_pub.get_subscription_count():  # ~10 ms a set: for a viewer only
                self.markers_pub.publish(
                    markers_to_msg(
                        out, self.world_frame, self.marker_lifetime_s, skeleton=self.skeleton
                    )
                )
            if out.table_changed:
                self.table_pub.publish(
                    identity_table_to_msg(
                        out.table, out.stamp_ns, self.world_frame, self.cameras, out.events
                    )
                )
                for event in out.events:
                    self.get_logger().info(f"identity: {event}")
            self.diagnostics.tick("frame_sets")
            self._report_identities(out)
            self._report_world(out.world)
            self._report_cameras(out.camera_health)

    def _check_unknown_tracks(self) -> None:
        """Warn (once per topic) and count tracks published under a namespace not in ``cameras``."""
        known = set(self.tracks_topics)
        for name, types in self.get_topic_names_and_types():
            if (
                name in known
                or name in self._unknown_topics
                or not name.endswith("/tracks")
                or "muppet3d_ros/msg/Detection2DArray" not in types
                or not self.get_publishers_info_by_topic(name)
            ):
                continue
            self._unknown_topics.add(name)
            self.diagnostics.count("unknown_tracks_topics")
            self.get_logger().warning(
                f"{name} has a tracks publisher but its camera is not fused (cameras="
                f"{self.cameras}): its messages are ignored; add the camera to the cameras "
                "parameter and the calibration, or fix the tracker's namespace"
            )

    def _report_identities(self, out: Any) -> None:
        keys = {f"identity/{i}" for i in out.ids.tolist()}
        for key in self._identity_keys - keys:
            self.diagnostics.values.pop(key, None)
        for ident, state in zip(out.ids.tolist(), out.state.tolist(), strict=True):
            self.diagnostics.set(f"identity/{ident}", STATE_NAMES.get(state, str(state)))
        self._identity_keys = keys

    def _report_world(self, world: Any) -> None:
        """The world frame's up axis and floor, logged and reported whenever they change."""
        if world is self._world:  # the fusion replaces it when it learns or is told more
            return
        self._world = world
        self.diagnostics.set("world", world.describe())
        self.get_logger().info(f"world frame: {world.describe()}")

    def _report_cameras(self, health: dict[str, dict[str, Any]]) -> None:
        """The fusion's per-camera consistency: a WARN naming each flagged camera, and its error."""
        for cam, h in health.items():
            self.diagnostics.set(f"camera_error_px/{cam}", f"{h['error_px']:.2f}")
        flagged = {cam: h for cam, h in health.items() if h["flagged"]}
        for cam in sorted(set(flagged) - self._flagged):
            h = flagged[cam]
            self.get_logger().warning(
                f"camera {cam} disagrees with the others: {h['reason']} (error "
                f"{h['error_px']:.1f} px over {h['frames']} frame sets); check its calibration"
            )
        self._flagged = set(flagged)
        if flagged:
            text = "; ".join(
                f"{cam} flagged: {h['reason']} ({h['error_px']:.1f} px over {h['frames']} frames)"
                for cam, h in sorted(flagged.items())
            )
            self.diagnostics.task("cameras", DiagnosticStatus.WARN, text)
        elif health:
            self.diagnostics.task("cameras", DiagnosticStatus.OK, "every camera agrees")

    def _report_sync_figures(self) -> None:
        """The synchroniser's counters, staleness, lag and phase, once per diagnostics period."""
        now = self._sync_now_ns()
        for name, value in self.sync.counters.items():
            self.diagnostics.set(f"sync/{name}", value)
        live = set(self.sync.live_cameras(now))
        for cam, age in self.sync.staleness_s(now).items():
            self.diagnostics.set(f"staleness_s/{cam}", f"{age:.3f}")
            self.diagnostics.set(f"live/{cam}", cam in live)
        # Upstream lag is latency, waited for; it never marks a camera as faulty.
        for cam, lag in self.sync.arrival_lag_s().items():
            self.diagnostics.set(f"arrival_lag_ms/{cam}", f"{lag * 1e3:.1f}")
        for cam, phase in self.sync.capture_phases_s().items():
            self.diagnostics.set(f"capture_phase_ms/{cam}", f"{phase * 1e3:.2f}")

    def _report_sync(self) -> None:
        """Events as they happen, and the health of the camera set, on every poll."""
        live = set(self.sync.live_cameras(self._sync_now_ns()))
        for kind, event in self.sync.pop_events():
            if kind in ("went_stale", "rejoined", "resets"):
                self.get_logger().info(f"sync: {event}")
            else:
                self._warn(f"sync/{kind}", f"sync: {event}")
        if len(live) < self.sync.min_views:
            self.diagnostics.status(DiagnosticStatus.WARN, f"only {sorted(live)} publishing")
        else:
            self.diagnostics.status(DiagnosticStatus.OK, "ok")


def main(args: list[str] | None = None) -> int:
    """Console entry point ``fusion_node``."""
    return run(FusionNode, args)
