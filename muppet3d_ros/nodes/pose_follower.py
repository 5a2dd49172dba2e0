"""Example downstream consumer: follow one identity's head, as a VR stimulus node would.

Subscribes ``/muppet3d/poses`` and the latched ``/muppet3d/identities``;
publishes the followed animal's head pose on ``~/head_pose``
(``geometry_msgs/PoseStamped``, world frame, stamp of the source images) and
logs the end-to-end latency from image stamp to reception.

    ros2 run muppet3d_ros pose_follower --ros-args -p follow_id:=3 -p skeleton:=mouse

The ``skeleton`` parameter (default ``pigeon``) says which keypoints make the
head (its file's ``head:`` section); the poses' keypoints are taken by the names
they carry. A skeleton without a head is refused at start-up: there is no head
pose to follow.
"""

from __future__ import annotations

import sys
from typing import Any

import numpy as np
from geometry_msgs.msg import PoseStamped
from rcl_interfaces.msg import IntegerRange, ParameterDescriptor, SetParametersResult
from rclpy.node import Node
from rclpy.parameter import Parameter

from muppet3d_ros.msg import AnimalPose3D, AnimalPose3DArray, IdentityTable

from ..core.head import head_pose
from ..core.keypoints import SkeletonError
from ..messages import KEYPOINT_NAMES_MISMATCH, stamp_to_ns
from .common import (
    Diagnostics,
    StartupError,
    latched_qos,
    qos_from_params,
    run,
    skeleton_param,
    subscribe,
)

LOG_THROTTLE_S = 5.0


class PoseFollower(Node):
    def __init__(self, **node_options: Any) -> None:
        # node_options (namespace, cli_args, ...) place the node in a shared process.
        super().__init__("pose_follower", **node_options)
        # -1: follow the lowest confirmed id present, switching only when it disappears.
        follow = ParameterDescriptor(
            description="identity to follow; -1: the lowest confirmed one (settable at run time)",
            integer_range=[IntegerRange(from_value=-1, to_value=2**31 - 1, step=1)],
        )
        self.follow_id = int(self.declare_parameter("follow_id", -1, follow).value)
        self.skeleton = skeleton_param(self)
        if self.skeleton.head is None:
            raise StartupError(
                f"skeleton {self.skeleton.name!r} defines no head (no 'head:' section with "
                "front and back keypoints), so pose_follower has no head pose to follow; give "
                "it a skeleton file with a head section, or do not start it"
            )
        # rclpy has checked type and range by the time this runs.
        self.add_on_set_parameters_callback(self._on_set_parameters)
        self.diagnostics = Diagnostics(self)
        self.table: IdentityTable | None = None
        self.current = self.follow_id
        qos = qos_from_params(self, "poses", "reliable")
        subscribe(
            self,
            AnimalPose3DArray,
            "/muppet3d/poses",
            self.on_poses,
            qos,
            "Set poses_reliability to match the fusion node.",
        )
        subscribe(self, IdentityTable, "/muppet3d/identities", self.on_table, latched_qos())
        self.pub = self.create_publisher(PoseStamped, "~/head_pose", 10)
        self.get_logger().info(f"following id {self.follow_id} (-1: lowest confirmed)")

    def _on_set_parameters(self, params: list[Parameter]) -> SetParametersResult:
        for param in params:
            if param.name == "follow_id":
                self.follow_id = self.current = int(param.value)
                self.get_logger().info(f"now following id {self.follow_id} (-1: lowest confirmed)")
        return SetParametersResult(successful=True)

    def on_table(self, msg: IdentityTable) -> None:
        self.table = msg
        for event in msg.events:
            self.get_logger().info(f"identity table: {event}")

    def pick(self, msg: AnimalPose3DArray) -> AnimalPose3D | None:
        by_id = {a.id: a for a in msg.animals}
        if self.follow_id >= 0:
            return by_id.get(self.follow_id)
        if self.current not in by_id:
            confirmed = sorted(
                i for i, a in by_id.items() if a.state == AnimalPose3D.STATE_CONFIRMED
            )
            if not confirmed:
                return None
            self.current = confirmed[0]
            self.get_logger().info(f"now following id {self.current}")
        return by_id[self.current]

    def on_poses(self, msg: AnimalPose3DArray) -> None:
        latency = (self.get_clock().now().nanoseconds - stamp_to_ns(msg.header.stamp)) * 1e-9
        self.diagnostics.latency("image_to_follower", latency)
        self.diagnostics.tick("poses")
        animal = self.pick(msg)
        if animal is None:
            self.diagnostics.count("not_seen")
            return
        try:
            order = self.skeleton.reorder_index(msg.keypoint_names)
        except SkeletonError as exc:
            self.diagnostics.count(f"rejected/{KEYPOINT_NAMES_MISMATCH}")
            self.get_logger().error(
                f"poses on /muppet3d/poses: {exc}", throttle_duration_sec=LOG_THROTTLE_S
            )
            return
        kp = np.array([(p.x, p.y, p.z) for p in animal.keypoints], dtype=np.float64)[order]
        head = head_pose(kp, self.skeleton)
        if head is None:
            self.diagnostics.count("head_not_triangulated")
            return
        out = PoseStamped()
        out.header = msg.header
        out.pose.position.x, out.pose.position.y, out.pose.position.z = head.position.tolist()
        q = head.quaternion.tolist()
        out.pose.orientation.x, out.pose.orientation.y = q[0], q[1]
        out.pose.orientation.z, out.pose.orientation.w = q[2], q[3]
        self.pub.publish(out)
        self.diagnostics.set("following", animal.id)
        self.diagnostics.set("latency_ms_last", f"{latency * 1e3:.1f}")


def main(args: list[str] | None = None) -> None:
    sys.exit(run(PoseFollower, args))
