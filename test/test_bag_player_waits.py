"""The bag player holds its first message until the named readers report their end matched."""

from __future__ import annotations

from pathlib import Path

import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from ros_process import spin_until, start, stop
from std_msgs.msg import String

from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.bag.writer import BagWriter

TS = make_typestore()
N = 20


@pytest.fixture()
def bag(tmp_path: Path) -> Path:
    path = tmp_path / "bag"
    with BagWriter(path) as w:
        w.add_topic("/text", "std_msgs/msg/String")
        for i in range(N):
            w.write(
                "/text",
                1_700_000_000_000_000_000 + i * 10_000_000,
                TS.types["std_msgs/msg/String"](data=f"m{i}"),
            )
    return path


def _report(pub, matched: int) -> None:
    # What our nodes publish: "<node>: <task>" with a publishers/<topic> count.
    status = DiagnosticStatus(
        name="/gate_node: status", values=[KeyValue(key="publishers/text", value=str(matched))]
    )
    pub.publish(DiagnosticArray(status=[status]))


def test_the_player_waits_until_the_reader_reports_the_link_matched(node, bag: Path) -> None:
    received: list[String] = []
    node.create_subscription(String, "/text", received.append, 100)
    diagnostics = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
    args = ["--ros-args", "-p", f"bag:={bag}", "-p", "wait_for_subscribers:=1"]
    proc = start("bag_player", [*args, "-p", "wait_for_nodes:=[/gate_node]"])
    try:
        # Our subscription matches the player's publisher, but the named node says
        # its end has not: nothing may be played yet.
        assert spin_until(node, lambda: node.count_publishers("/text") > 0, timeout=30)
        for _ in range(20):
            _report(diagnostics, 0)
            spin_until(node, lambda: False, timeout=0.1)
        assert received == [] and proc.poll() is None
        assert spin_until(node, lambda: _report(diagnostics, 1) or len(received) == N, timeout=30)
        assert [m.data for m in received] == [f"m{i}" for i in range(N)]
        proc.wait(timeout=30)  # the end of the bag ends the player
    finally:
        code, out = stop(proc)
    assert code == 0, out
