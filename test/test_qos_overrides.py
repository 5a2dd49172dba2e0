"""rclpy's standard ``qos_overrides`` parameters set the QoS of the graph's data links."""

from __future__ import annotations

from rclpy.qos import ReliabilityPolicy

from muppet3d_ros.nodes.fusion_node import FusionNode
from muppet3d_ros.nodes.tracker_node import TrackerNode


def test_qos_overrides_reach_a_trackers_input_and_output(in_process):
    tracker, probe, spin = in_process(
        TrackerNode,
        "-p",
        "cameras:=[cam0]",
        "-p",
        "qos_overrides./cam0/detections.subscription.reliability:=best_effort",
        "-p",
        "qos_overrides./cam0/tracks.publisher.depth:=3",
    )

    def endpoints():
        subs = probe.get_subscriptions_info_by_topic("/cam0/detections")
        pubs = probe.get_publishers_info_by_topic("/cam0/tracks")
        return subs, pubs

    assert spin(lambda: all(endpoints()))
    (sub,), (pub,) = endpoints()
    assert sub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert pub.qos_profile.reliability == ReliabilityPolicy.RELIABLE  # as tracker.yaml asks
    assert tracker.publishers_by_camera["cam0"].qos_profile.depth == 3


def test_qos_overrides_reach_the_fusions_poses(in_process):
    _, probe, spin = in_process(
        FusionNode,
        "--params-file",
        "config/fusion.yaml",
        "-p",
        "calibration:=config/calibration_example.yaml",
        "-p",
        "qos_overrides./muppet3d/poses.publisher.reliability:=best_effort",
    )
    assert spin(lambda: probe.get_publishers_info_by_topic("/muppet3d/poses"))
    (pub,) = probe.get_publishers_info_by_topic("/muppet3d/poses")
    assert pub.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
