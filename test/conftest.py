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
