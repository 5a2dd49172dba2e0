"""Start real node processes for tests, and stop them the way a terminal does."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Sequence
from pathlib import Path

import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
# Longest wait for a node process to be up and matched: importing torch and loading a
# model alone takes 10-40 s on a loaded 2-core machine. A condition ends it sooner.
STARTUP_S = 120.0


def start(executable: str, args: Sequence[str] = (), **popen: object) -> subprocess.Popen:
    """Start ``executable`` (a console script of the venv, or a path) with ``args``."""
    path = BIN / executable if (BIN / executable).exists() else Path(executable)
    return subprocess.Popen(
        [str(path), *args],
        cwd=ROOT,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        **popen,  # type: ignore[arg-type]
    )


def stop(
    proc: subprocess.Popen, sig: int = signal.SIGINT, timeout: float = 15.0
) -> tuple[int, str]:
    """Send ``sig`` and wait; returns (exit code, everything the process printed)."""
    if proc.poll() is None:
        proc.send_signal(sig)
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        out, _ = proc.communicate()
        return -9, out
    return proc.returncode, out


def spin_until(node: Node, condition: object, timeout: float = 20.0) -> bool:
    """Spin ``node`` until ``condition()`` is true or ``timeout`` seconds pass."""
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if condition():  # type: ignore[operator]
            return True
        rclpy.spin_once(node, timeout_sec=0.05)
    return bool(condition())  # type: ignore[operator]


def node_diagnostics(node: Node, fqn: str) -> dict[str, str]:
    """The latest ``/diagnostics`` values of node ``fqn``, kept up to date while ``node`` spins."""
    values: dict[str, str] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        for status in msg.status:
            # diagnostic_updater style: "<node>: <task>", one status per task.
            if status.name.partition(": ")[0] == fqn:
                values.update({kv.key: kv.value for kv in status.values})

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 10)
    return values


def matched_both_ways(values: dict[str, str], pubs: Sequence, subs: Sequence) -> bool:
    """Whether every link between the test and a node has matched at both ends.

    Our ends: our publishers see a subscription, our subscriptions a publisher.
    The node's ends: its diagnostics (``values``, from :func:`node_diagnostics`)
    count a publisher on each topic we publish and a subscriber on each we
    read. Discovery finishes at the two ends at different times, and a message
    sent before the far end has matched can be lost.
    """
    return (
        all(p.get_subscription_count() > 0 for p in pubs)
        and all(s.get_publisher_count() > 0 for s in subs)
        and all(int(values.get(f"publishers{p.topic_name}", 0)) > 0 for p in pubs)
        and all(int(values.get(f"subscribers{s.topic_name}", 0)) > 0 for s in subs)
    )
