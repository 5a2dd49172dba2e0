"""Example downstream consumer: follow one identity's head, as a VR stimulus node would.

A template for a lab's own closed-loop node. It subscribes

- ``/muppet3d/poses`` best effort, keep last 1: a slow consumer gets the newest
  pose, never a backlog;
- ``/muppet3d/predicted`` (keep last 1): the fusion's poses moved to "now",
  used while fresh (:meth:`~muppet3d_ros.core.follow.Follower.prefer_predicted`),
  else the newest pose;
- the latched ``/muppet3d/identities``: its events by code (a reset, a retired
  id, one given back, an ambiguity; :mod:`~muppet3d_ros.core.follow`);
- ``/tf`` and ``/tf_static``: the display frame's place in the world
  (:class:`~muppet3d_ros.core.transforms.TransformBuffer`; tf2 is not needed),

and publishes the followed animal's head pose (the fusion's, ``has_head``) on
``~/head_pose`` (``geometry_msgs/PoseStamped``) in ``display_frame`` (default
empty: the poses' world frame, no transform). Its stamp is the instant the pose
is for: the source images' for a pose, the predicted instant for a prediction.
Which animal may drive the stimulus (state, views, confidence, age) is
:meth:`~muppet3d_ros.core.follow.Follower.usable`'s decision.

Latency (diagnostics ``image_to_head_pose``: source image stamp to publication,
p50/p99) is measured on the node's clock, so it means something when the
stamps are on that clock: live cameras, or a replay with ``use_sim_time`` and
the player's ``/clock``. A replay without it stamps images with the
recording's time while the clock is the wall's; the follower then counts
``latency/stamps_off_clock`` and warns once instead of reporting nonsense (the
fusion's predictions to a wall-clock "now" hold nothing either, and the
follower falls back to the newest pose).

    ros2 run muppet3d_ros pose_follower --ros-args -p follow_id:=3 -p display_frame:=screen

The ``skeleton`` parameter (default ``pigeon``) must declare a head; the poses'
keypoints are taken by the names they carry.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile
from scipy.spatial.transform import Rotation
from tf2_msgs.msg import TFMessage

from muppet3d_ros.msg import AnimalPose3D, AnimalPose3DArray, IdentityTable, PredictedPose3DArray

from ..core.config_docs import flat_docs
from ..core.follow import Candidate, FollowConfig, Follower, head_candidate
from ..core.keypoints import SkeletonError
from ..core.transforms import TransformBuffer
from ..messages import KEYPOINT_NAMES_MISMATCH, stamp_to_ns
from .diagnostics import Diagnostics
from .lifecycle import StartupError, run
from .params import skeleton_param
from .qos import latched_qos, qos_from_params
from .topics import subscribe

LOG_THROTTLE_S = 5.0
# Stamps further than this from the node's clock are not on it (a replay without sim time).
CLOCK_MISMATCH_S = 10.0


class PoseFollower(Node):
    def __init__(self, **node_options: Any) -> None:
        # node_options (namespace, cli_args, ...) place the node in a shared process.
        super().__init__("pose_follower", **node_options)
        follow = ParameterDescriptor(
            description="identity to follow; -1: the lowest confirmed one (settable at run time)",
            integer_range=[IntegerRange(from_value=-1, to_value=2**31 - 1, step=1)],
        )
        docs = flat_docs(FollowConfig())

        def declare(name: str, default: Any) -> Any:
            text = f"{docs[name]} (read-only)"
            return self.declare_parameter(
                name, default, ParameterDescriptor(description=text, read_only=True)
            )

        follow_id = int(self.declare_parameter("follow_id", -1, follow).value)
        self.display_frame = str(
            self.declare_parameter(
                "display_frame",
                "",
                ParameterDescriptor(
                    description="frame the head pose is published in, through tf; empty: the "
                    "poses' own frame",
                    read_only=True,
                ),
            ).value
        )
        self.skeleton = skeleton_param(self)
        if self.skeleton.head is None:
            raise StartupError(
                f"skeleton {self.skeleton.name!r} defines no head (no 'head:' section with "
                "front and back keypoints), so pose_follower has no head pose to follow; give "
                "it a skeleton file with a head section, or do not start it"
            )
        head = self.skeleton.head
        self._head_idx = sorted(
            {head.front, *head.back, *(i for i in (head.left, head.right) if i is not None)}
        )
        try:
            config = FollowConfig(
                follow_id=follow_id,
                min_views=int(declare("min_views", 2).value),
                min_confidence=float(declare("min_confidence", 0.3).value),
                max_age_s=float(declare("max_age_s", 0.5).value),
                prediction_timeout_s=float(declare("prediction_timeout_s", 0.1).value),
            )
        except ValueError as exc:
            raise StartupError(f"pose_follower parameters: {exc}") from exc
        self.follower = Follower(config)
        self.tf = TransformBuffer()
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.diagnostics = Diagnostics(self)
        self.table: IdentityTable | None = None
        self._newest_pose_ns: int | None = None
        self._newest_poses: AnimalPose3DArray | None = None
        self._drawn_pose_ns: int | None = None  # the newest pose's stamp once published
        self._warned_clock = False
        poses_qos = qos_from_params(self, "poses", "best_effort", depth=1)
        fix = "Set poses_reliability to match the fusion node."
        d = self.diagnostics
        # Relative, as the fusion's outputs: a graph started in a namespace keeps its topics.
        subscribe(self, AnimalPose3DArray, "muppet3d/poses", self.on_poses, poses_qos, fix, d)
        subscribe(
            self,
            PredictedPose3DArray,
            "muppet3d/predicted",
            self.on_predicted,
            QoSProfile(depth=1),
        )
        subscribe(self, IdentityTable, "muppet3d/identities", self.on_table, latched_qos())
        subscribe(self, TFMessage, "/tf", self.on_tf, QoSProfile(depth=100))
        subscribe(self, TFMessage, "/tf_static", self.on_tf, latched_qos(depth=100))
        self.pub = self.create_publisher(PoseStamped, "~/head_pose", 10)
        frame = self.display_frame or "the poses' world frame"
        self.get_logger().info(f"following id {follow_id} (-1: lowest confirmed) in {frame}")

    @property
    def follow_id(self) -> int:
        return self.follower.config.follow_id

    @property
    def current(self) -> int | None:
        return self.follower.current

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == "follow_id":
                self.follower.follow(int(param.value))
                self.get_logger().info(f"now following id {param.value} (-1: lowest confirmed)")
        return SetParametersResult(successful=True)

    def _now_ns(self) -> int:
        return self.get_clock().now().nanoseconds

    # ------------------------------------------------------------- inputs

    def on_table(self, msg: IdentityTable) -> None:
        self.table = msg
        for text, event in zip(msg.events, msg.event_codes, strict=False):
            said = self.follower.on_event(event.code, event.ids)
            if said:
                self.diagnostics.count(f"events/{event.code}")
                self.get_logger().warning(f"{said} ({text})")

    def on_tf(self, msg: TFMessage) -> None:
        for tf in msg.transforms:
            t, q = tf.transform.translation, tf.transform.rotation
            try:
                self.tf.set(
                    tf.header.frame_id, tf.child_frame_id, (t.x, t.y, t.z), (q.x, q.y, q.z, q.w)
                )
            except ValueError as exc:
                self.diagnostics.count("rejected/tf")
                self.get_logger().error(f"tf: {exc}", throttle_duration_sec=LOG_THROTTLE_S)

    def on_poses(self, msg: AnimalPose3DArray) -> None:
        self.diagnostics.tick("poses")
        stamp = stamp_to_ns(msg.header.stamp)
        self._newest_pose_ns = stamp
        self._newest_poses = msg
        if self.follower.prefer_predicted(self._now_ns(), stamp):
            return  # the predicted stream draws the stimulus
        self._follow(msg, msg.header.stamp, stamp, "pose")

    def on_predicted(self, msg: PredictedPose3DArray) -> None:
        self.diagnostics.tick("predicted")
        source = stamp_to_ns(msg.source_stamp)
        self.follower.predicted_arrived(self._now_ns(), source)
        if not self.follower.prefer_predicted(self._now_ns(), self._newest_pose_ns):
            return
        if not self._follow(msg, msg.header.stamp, source, "predicted"):
            # Nothing usable predicted (a far-off "now" in a replay): the newest pose.
            # Once per pose: the predicted stream's rate must not repeat a stale one.
            poses = self._newest_poses
            if poses is not None and source == self._newest_pose_ns != self._drawn_pose_ns:
                self._follow(poses, poses.header.stamp, source, "pose")

    # ------------------------------------------------------------- output

    def _candidate(self, animal: AnimalPose3D, order: np.ndarray) -> Candidate:
        idx = order[self._head_idx]
        n = len(animal.keypoints)

        def per_keypoint(values: Any, dtype: type, missing: Any) -> np.ndarray:
            # A message without the array (or of another length) tells nothing of it.
            arr = np.asarray(values, dtype=dtype)
            return arr[idx] if len(arr) == n else np.full(len(idx), missing, dtype)

        ok = per_keypoint(animal.valid, bool, True)
        return head_candidate(
            animal.id,
            animal.state,
            animal.has_head,
            per_keypoint(animal.num_views, np.int64, 0),
            np.where(ok, per_keypoint(animal.confidence, np.float64, 0.0), 0.0),
            animal.age_s,
        )

    def _follow(self, msg: Any, stamp: Any, source_ns: int, kind: str) -> bool:
        """Publish the followed head of ``msg`` (poses or predicted); whether it did."""
        try:
            order = self.skeleton.reorder_index(msg.keypoint_names)
        except SkeletonError as exc:
            self.diagnostics.count(f"rejected/{KEYPOINT_NAMES_MISMATCH}")
            self.get_logger().error(f"{kind} message: {exc}", throttle_duration_sec=LOG_THROTTLE_S)
            return False
        animals = {a.id: a for a in msg.animals}
        chosen = self.follower.choose([self._candidate(a, order) for a in msg.animals])
        if chosen is None:
            self.diagnostics.count(f"not_followed/{kind}")
            return False
        out = self._in_display_frame(animals[chosen.id].head, msg.header.frame_id)
        if out is None:
            return False
        out.header.stamp = stamp
        self.pub.publish(out)
        if kind == "pose":
            self._drawn_pose_ns = source_ns
        self.diagnostics.tick(f"head_pose/{kind}")
        self.diagnostics.set("following", chosen.id)
        self._measure_latency(source_ns)
        return True

    def _in_display_frame(self, head: Any, world: str) -> PoseStamped | None:
        target = self.display_frame or world
        tf = self.tf.lookup(target, world)
        if tf is None:
            self.diagnostics.count("no_transform")
            self.get_logger().warning(
                f"no transform from {world!r} to display_frame {target!r} on /tf or /tf_static "
                "yet; publish one (static_transform_publisher) or leave display_frame empty",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
            return None
        p, q = head.position, head.orientation
        position = tf.apply(np.array([p.x, p.y, p.z]))
        quat = (tf.rotation * Rotation.from_quat([q.x, q.y, q.z, q.w])).as_quat()
        out = PoseStamped()
        out.header.frame_id = target
        out.pose.position.x, out.pose.position.y, out.pose.position.z = position.tolist()
        o = out.pose.orientation
        o.x, o.y, o.z, o.w = (float(v) for v in quat)
        return out

    def _measure_latency(self, source_ns: int) -> None:
        latency = (self._now_ns() - source_ns) * 1e-9
        if abs(latency) > CLOCK_MISMATCH_S:
            self.diagnostics.count("latency/stamps_off_clock")
            if not self._warned_clock:
                self._warned_clock = True
                self.get_logger().warning(
                    f"image stamps are {latency:.0f} s off this node's clock (a replay without "
                    "use_sim_time?): latency not measured; run with use_sim_time and /clock"
                )
            return
        self.diagnostics.latency("image_to_head_pose", latency)
        self.diagnostics.set("latency_ms_last", f"{latency * 1e3:.1f}")


def main(args: list[str] | None = None) -> None:
    sys.exit(run(PoseFollower, args))
