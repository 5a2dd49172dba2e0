"""Test-session settings shared by every test module."""

from __future__ import annotations

import os
import random

# Each test session gets its own DDS domain on loopback, so parallel sessions
# (or a demo running beside the tests) never see each other's topics. Test
# modules use this one; none picks a fixed domain of its own.
os.environ.setdefault("ROS_DOMAIN_ID", str(random.Random(os.getpid()).randint(20, 99)))
os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
