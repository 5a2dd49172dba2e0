"""Each node executable starts from config/ parameters, joins the ROS graph, and stops cleanly."""

from __future__ import annotations

import os
import select
import signal
import sys
import time
from pathlib import Path

import pytest
import rclpy
from diagnostic_msgs.msg import DiagnosticArray
from ros_process import ROOT, spin_until, start, stop

from muppet3d_ros.nodes.lifecycle import TEARDOWN_TIMEOUT_S

CONFIG = ROOT / "config"


def node_cases(tmp: Path) -> dict[str, tuple[str, list[str]]]:
    """executable -> (fully qualified node name, its --ros-args)."""
    return {
        "pose_node": (
            "/cam0/pose_node",
            ["-r", "__ns:=/cam0", "--params-file", str(CONFIG / "pose.yaml")],
        ),
        "tracker_node": (
            "/cam0/tracker_node",
            ["-r", "__ns:=/cam0", "--params-file", str(CONFIG / "tracker.yaml")],
        ),
        "fusion_node": (
            "/fusion_node",
            [
                "--params-file",
                str(CONFIG / "fusion.yaml"),
                "-p",
                f"calibration:={CONFIG / 'calibration_example.yaml'}",
            ],
        ),
        "bag_player": (
            "/bag_player",
            ["-p", f"bag:={ROOT / 'bags/sample/bag'}", "-p", "loop:=true", "-p", "rate:=0.1"],
        ),
        "bag_recorder": ("/bag_recorder", ["-p", f"output:={tmp / 'recorded'}"]),
        "pose_follower": ("/pose_follower", []),
    }


def wait_for_node(name: str, timeout: float = 30.0) -> bool:
    rclpy.init()
    probe = rclpy.create_node("lifecycle_probe")
    try:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            names = {f"{ns.rstrip('/')}/{n}" for n, ns in probe.get_node_names_and_namespaces()}
            if name in names:
                return True
            rclpy.spin_once(probe, timeout_sec=0.2)
        return False
    finally:
        probe.destroy_node()
        rclpy.try_shutdown()


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["SIGINT", "SIGTERM"])
@pytest.mark.parametrize(
    "executable",
    ["pose_node", "tracker_node", "fusion_node", "bag_player", "bag_recorder", "pose_follower"],
)
def test_node_starts_from_config_and_stops_cleanly(
    executable: str, sig: int, tmp_path: Path
) -> None:
    name, args = node_cases(tmp_path)[executable]
    proc = start(executable, ["--ros-args", *args])
    try:
        joined = wait_for_node(name)
    finally:
        code, out = stop(proc, sig)
    assert joined, f"{name} never appeared in the graph:\n{out[-3000:]}"
    assert code == 0, f"{executable} exited {code} on {signal.Signals(sig).name}:\n{out[-3000:]}"
    assert "Traceback" not in out, out[-3000:]


def catches_sigterm(pid: int) -> bool:
    """Whether process ``pid`` has a SIGTERM handler (its SigCgt mask in /proc)."""
    try:
        status = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return False
    mask = next(
        int(line.split()[1], 16) for line in status.splitlines() if line.startswith("SigCgt")
    )
    return bool(mask & (1 << (signal.SIGTERM - 1)))


@pytest.mark.parametrize("delay_s", [0.0, 0.3])
@pytest.mark.parametrize("executable", ["tracker_node", "fusion_node", "pose_node"])
def test_sigterm_while_still_importing_is_a_clean_stop(
    executable: str, delay_s: float, tmp_path: Path
) -> None:
    # A supervisor may stop a graph it has just started, before rclpy is even imported.
    # Until the interpreter has run the entry point's first line no program can catch
    # the signal, so the clock starts when the process does.
    _, args = node_cases(tmp_path)[executable]
    proc = start(executable, ["--ros-args", *args])
    deadline = time.monotonic() + 60
    while not catches_sigterm(proc.pid) and time.monotonic() < deadline:
        time.sleep(0.005)
    assert catches_sigterm(proc.pid), f"{executable} never installed its SIGTERM handler"
    time.sleep(delay_s)
    code, out = stop(proc, signal.SIGTERM)
    assert code == 0, f"{executable} exited {code} on SIGTERM after {delay_s} s:\n{out[-3000:]}"
    assert "Traceback" not in out, out[-3000:]


def test_sigusr1_prints_the_stacks_and_the_node_keeps_running(tmp_path: Path) -> None:
    name, args = node_cases(tmp_path)["tracker_node"]
    proc = start("tracker_node", ["--ros-args", *args])
    rclpy.init()
    probe = rclpy.create_node("stack_probe")
    published: list[object] = []
    probe.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: published.extend(s for s in m.status if s.name.startswith(f"{name}:")),
        10,
    )
    try:
        # Diagnostics come from a timer: the node is in its spin, not still starting.
        assert spin_until(probe, lambda: published, timeout=60), "the node never spun"
        proc.send_signal(signal.SIGUSR1)
        published.clear()
        # Still publishing after the dump: it kept running.
        alive = spin_until(probe, lambda: published and proc.poll() is None, timeout=60)
    finally:
        probe.destroy_node()
        rclpy.try_shutdown()
        code, out = stop(proc)
    assert alive, out[-3000:]
    assert code == 0, out[-3000:]
    assert "most recent call first" in out and "spin" in out, out[-3000:]


HANGING_TEARDOWN = """
import sys
import time
from rclpy.node import Node
from muppet3d_ros.nodes.lifecycle import run


class Stuck(Node):
    def __init__(self):
        super().__init__(sys.argv[1])
        self.get_logger().info("up")

    def destroy_node(self):
        time.sleep(60.0)  # stands for a DDS teardown that never returns


raise SystemExit(run(Stuck))
"""


def read_until(proc, text: str, timeout: float) -> str:
    """What ``proc`` prints up to and including the first line holding ``text``."""
    seen: list[str] = []
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        ready, _, _ = select.select([proc.stdout], [], [], 0.1)
        line = proc.stdout.readline() if ready else ""
        seen.append(line)
        if text in line or (not line and proc.poll() is not None):
            break
    return "".join(seen)


def test_a_hanging_middleware_teardown_still_ends_the_node_cleanly(tmp_path: Path) -> None:
    script = tmp_path / "stuck.py"
    script.write_text(HANGING_TEARDOWN)
    # A name of this run only: a node of another run on this ROS domain, gone without
    # leaving the graph, must not pass for it.
    name = f"stuck_teardown_{os.getpid()}_{time.monotonic_ns()}"
    proc = start(sys.executable, [str(script), name])
    try:
        # Up once its constructor has finished (it logs last), not when the graph
        # first lists it: a signal in between is a stop during start-up.
        before = read_until(proc, "]: up", timeout=60)
        assert "]: up" in before, before[-3000:]
        assert wait_for_node(f"/{name}")
    finally:
        began = time.monotonic()
        code, out = stop(proc, timeout=30.0)
        took = time.monotonic() - began
    assert code == 0, out[-3000:]
    assert "middleware teardown did not finish" in out and "destroy_node" in out, out[-3000:]
    # The teardown timeout plus a margin for a loaded machine; a kill would take 30 s.
    assert took < TEARDOWN_TIMEOUT_S + 10.0, took


SHUTDOWN_RACE = """
import sys
import rclpy
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from muppet3d_ros.nodes.lifecycle import run


def spin(executor):
    # What rclpy does when a signal shuts the context down between two waits.
    if sys.argv[1] == "signalled":
        rclpy.shutdown()
    raise rclpy._rclpy_pybind11.RCLError("failed to initialize wait set: context is not valid")


SingleThreadedExecutor.spin = spin
raise SystemExit(run(lambda: Node("shutdown_race"), sys.argv[:1]))
"""


@pytest.mark.parametrize("case", ["signalled", "not_signalled"])
def test_a_wait_set_failing_after_a_signal_is_a_clean_stop(case: str, tmp_path: Path) -> None:
    script = tmp_path / "race.py"
    script.write_text(SHUTDOWN_RACE)
    proc = start(sys.executable, [str(script), case])
    out, _ = proc.communicate(timeout=60.0)
    code = proc.returncode
    if case == "signalled":
        assert code == 0 and "Traceback" not in out, out[-3000:]
    else:  # the same error with the context still up is a real failure
        assert code == 1 and "RCLError" in out, out[-3000:]


def test_the_graph_runner_tells_a_hung_teardown_from_a_failure(tmp_path: Path) -> None:
    from muppet3d_ros.live.graph import LocalGraph

    graph = LocalGraph(tmp_path)
    # What faulthandler prints when the stuck middleware call holds the interpreter lock.
    (tmp_path / "cam1.tracker_node.log").write_text(
        "[INFO] tracking /cam1/detections -> /cam1/tracks\nTimeout (0:00:08)!\n"
        'Thread 0x1 (most recent call first):\n  File "rclpy/node.py", line 1965 in destroy_node\n'
    )
    (tmp_path / "fusion_node.log").write_text("Traceback (most recent call last):\nValueError\n")
    codes = {"/cam1/tracker_node": 1, "/fusion_node": 1, "/bag_player": 0}
    assert graph.unclean_exits(codes) == {"/fusion_node": 1}
    assert graph.teardown_hung("/cam1/tracker_node") and not graph.teardown_hung("/bag_player")
