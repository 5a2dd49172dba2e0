"""Test-session settings shared by every test module."""

from __future__ import annotations

import os
import random

import pytest

# Each test session gets its own DDS domain on loopback, so parallel sessions
# (or a demo running beside the tests) never see each other's topics. Test
# modules use this one; none picks a fixed domain of its own.
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(20, 99)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")


@pytest.fixture()
def node(request: pytest.FixtureRequest):
    """An rclpy node in the test's own process, named for its module; shut down after."""
    import rclpy  # imported here: the ROS-free core's tests run where rclpy is not installed

    rclpy.init()
    n = rclpy.create_node(f"{request.module.__name__.rpartition('.')[2]}_probe")
    yield n
    n.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture()
def in_process(request: pytest.FixtureRequest):
    """A starter: rclpy with the given arguments, a node built by ``make`` and a probe node
    on one executor -> (node, probe, spin); everything is shut down after the test.

    ``spin(condition, timeout)`` spins until ``condition()`` holds or ``timeout`` s pass.
    """
    import time

    import rclpy
    from rclpy.executors import SingleThreadedExecutor

    made: list = []

    def start_node(make, *args: str):
        rclpy.init(args=["--ros-args", *args])
        node = make()
        probe = rclpy.create_node(f"{request.module.__name__.rpartition('.')[2]}_probe")
        executor = SingleThreadedExecutor()
        executor.add_node(node)
        executor.add_node(probe)
        made.extend([executor, node, probe])

        def spin(condition, timeout: float = 15.0) -> bool:
            deadline = time.monotonic() + timeout
            while time.monotonic() < deadline and not condition():
                executor.spin_once(timeout_sec=0.02)
            return bool(condition())

        return node, probe, spin

    yield start_node
    if made:
        executor, *nodes = made
        executor.shutdown()
        for node in nodes:
            node.destroy_node()
    rclpy.try_shutdown()


@pytest.fixture(scope="module")
def weights(tmp_path_factory):
    """Small random fast-pose weights for pose node processes."""
    import torch

    from muppet3d_ros.models.fast_pose import save_fast_pose
    from muppet3d_ros.models.fast_pose_net import FastPoseNet

    torch.manual_seed(0)
    path = tmp_path_factory.mktemp("pose") / "fast.pt"
    save_fast_pose(path, FastPoseNet(width=8), (320, 192))
    return path
