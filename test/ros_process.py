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
from rclpy.node import Node

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent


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
