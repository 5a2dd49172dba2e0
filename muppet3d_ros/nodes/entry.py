"""Console entry points of the nodes, which take SIGTERM as a clean stop from the first instant.

Importing a node pulls in rclpy, numpy, OpenCV or torch, which takes about a
second here; until ``rclpy.init`` installs its handlers, a SIGTERM (a launch
file or supervisor stopping a graph that has just started) would kill the
process with -15. This module imports nothing heavy: while the node imports,
SIGTERM ends the process with exit 0 (a stop during start-up is a normal stop,
as :func:`~muppet3d_ros.nodes.lifecycle.run` treats it). It exits at once rather
than raising: an exception inside a native module's import (torch) aborts the
process. Nothing is open yet, so there is nothing to close.

Every node also prints the Python stack of all its threads on a fatal signal
and on SIGUSR1, so a node that will not stop can be asked where it is stuck
(:meth:`~muppet3d_ros.live.graph.LocalGraph.stop` does so before it kills one).
"""

from __future__ import annotations

import faulthandler
import os
import signal
import sys
from collections.abc import Callable
from importlib import import_module
from types import FrameType


def _stop(signum: int, frame: FrameType | None) -> None:
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(0)


def _entry(module: str) -> Callable[[], int]:
    def main() -> int:
        signal.signal(signal.SIGTERM, _stop)
        faulthandler.enable()
        faulthandler.register(signal.SIGUSR1, all_threads=True)
        node_main = import_module(f"muppet3d_ros.nodes.{module}").main
        # From here rclpy handles SIGTERM (and closes what the node opened).
        signal.signal(signal.SIGTERM, signal.SIG_DFL)
        return node_main()

    main.__doc__ = f"Console entry point ``{module}``."
    return main


pose_node = _entry("pose_node")
tracker_node = _entry("tracker_node")
fusion_node = _entry("fusion_node")
bag_player = _entry("bag_player")
bag_recorder = _entry("bag_recorder")
pose_follower = _entry("pose_follower")
graph_node = _entry("graph_node")
