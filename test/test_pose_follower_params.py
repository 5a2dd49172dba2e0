"""pose_follower's follow_id is set at run time through SetParameters; bad values are refused."""

from __future__ import annotations

import time

import rclpy
from rcl_interfaces.srv import SetParameters
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter

from muppet3d_ros.nodes.pose_follower import PoseFollower


def test_follow_id_is_checked_and_applied():
    rclpy.init(args=[])
    follower = PoseFollower()
    probe = rclpy.create_node("follower_param_probe")
    executor = SingleThreadedExecutor()
    executor.add_node(follower)
    executor.add_node(probe)

    def spin(condition) -> bool:
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and not condition():
            executor.spin_once(timeout_sec=0.05)
        return bool(condition())

    def set_params(*params: Parameter):
        future = client.call_async(
            SetParameters.Request(parameters=[p.to_parameter_msg() for p in params])
        )
        assert spin(future.done)
        return future.result().results

    try:
        client = probe.create_client(SetParameters, "/pose_follower/set_parameters")
        assert spin(client.service_is_ready)
        (ok,) = set_params(Parameter("follow_id", value=4))
        assert ok.successful and (follower.follow_id, follower.current) == (4, 4)
        (word,) = set_params(Parameter("follow_id", value="banana"))
        (low,) = set_params(Parameter("follow_id", value=-2))
        (qos,) = set_params(Parameter("poses_reliability", value="best_effort"))
        assert not (word.successful or low.successful or qos.successful)
        assert "read-only" in qos.reason and follower.follow_id == 4
    finally:
        executor.shutdown()
        follower.destroy_node()
        probe.destroy_node()
        rclpy.try_shutdown()
