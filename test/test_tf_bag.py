"""A bag's /tf_static (tf2_msgs/TFMessage) plays: the player finds the type in this install."""

from __future__ import annotations

import subprocess
import sys

import rclpy
import yaml
from ros_process import ROOT, spin_until, stop
from tf2_msgs.msg import TFMessage

from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.bag.writer import BagWriter
from muppet3d_ros.nodes.qos import latched_qos

TS = make_typestore()


def _tf_bag(path):
    T = TS.types
    stamp = T["builtin_interfaces/msg/Time"](sec=5, nanosec=0)
    transform = T["geometry_msgs/msg/TransformStamped"](
        header=T["std_msgs/msg/Header"](stamp=stamp, frame_id="world"),
        child_frame_id="cam0_optical_frame",
        transform=T["geometry_msgs/msg/Transform"](
            translation=T["geometry_msgs/msg/Vector3"](x=1.0, y=2.0, z=3.0),
            rotation=T["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    with BagWriter(path) as w:
        w.add_topic("/tf_static", "tf2_msgs/msg/TFMessage", latched=True)
        w.write("/tf_static", 5_000_000_000, T["tf2_msgs/msg/TFMessage"](transforms=[transform]))


def test_player_plays_tf_static(tmp_path):
    _tf_bag(tmp_path / "bag")
    rclpy.init()
    node = rclpy.create_node("tf_bag_probe")
    got: list[TFMessage] = []
    node.create_subscription(TFMessage, "/tf_static", got.append, latched_qos())
    # Looping keeps the player (and its latched /tf_static) up until discovery is done.
    args = ["-p", f"bag:={tmp_path / 'bag'}", "-p", "loop:=true"]
    player = subprocess.Popen(
        [sys.executable, "-m", "muppet3d_ros.nodes.bag_player", "--ros-args", *args],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert spin_until(node, lambda: bool(got), timeout=30)
    finally:
        _, out = stop(player)
        node.destroy_node()
        rclpy.try_shutdown()
    assert "No module" not in out, out
    tf = got[0].transforms[0]
    assert (tf.child_frame_id, tf.transform.translation.z) == ("cam0_optical_frame", 3.0)


def test_rviz_config_shows_cameras_markers_and_the_followed_head():
    config = yaml.safe_load((ROOT / "config" / "muppet3d.rviz").read_text())
    manager = config["Visualization Manager"]
    assert manager["Global Options"]["Fixed Frame"] == "world"
    shown = {d["Class"].split("/")[1]: d.get("Topic", {}).get("Value") for d in manager["Displays"]}
    assert shown["TF"] is None
    assert shown["MarkerArray"] == "/muppet3d/markers"
    assert shown["Pose"] == "/pose_follower/head_pose"
