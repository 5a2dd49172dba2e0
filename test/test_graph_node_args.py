"""graph_node passes the process's use_sim_time and remap rules on to the nodes inside.

A launch file's ``use_sim_time:=true`` and remaps are meant for the whole graph:
run in one process, the recorder inside must log on the recording's clock, and
a remapped output must move for the fusion and for the paced player alike (the
replay would otherwise wait for acknowledgements on the old topic).
"""

from __future__ import annotations

from pathlib import Path

from ros_process import start, stop

from muppet3d_ros.bag.reader import BagReader
from muppet3d_ros.nodes.graph_node import forwarded_remaps

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "sample" / "bag"


def test_remaps_for_topics_are_passed_on_and_the_node_name_rules_are_not():
    argv = ["graph_node", "--ros-args", "-r", "__node:=g", "-r", "/a:=/b", "-p", "x:=1"]
    argv += ["--remap", "fusion_node:poses:=p", "-r", "__ns:=/rig", "--", "-r", "/c:=/d"]
    assert forwarded_remaps(argv) == ["-r", "/a:=/b", "-r", "fusion_node:poses:=p"]


def test_sim_time_and_a_remapped_output_reach_the_nodes_inside(tmp_path):
    with BagReader(BAG) as reader:
        stamps = [m.stamp_ns for m in reader.messages(["/cam0/detections"])]
    out = tmp_path / "rec"
    proc = start(
        "graph_node",
        [
            "--ros-args",
            "-p",
            "cameras:=[cam0, cam1, cam2, cam3]",
            "-p",
            f"bag:={BAG}",
            "-p",
            "pose:=false",
            "-p",
            "rate:=2.0",
            "-p",
            f"record:={out}",
            "-p",
            "record_topics:=[/lab/poses]",
            "-p",
            "use_sim_time:=true",
            "-r",
            "/muppet3d/poses:=/lab/poses",
        ],
    )
    try:
        proc.wait(timeout=300)
    finally:
        code, log = stop(proc)
    assert code == 0, log[-3000:]
    with BagReader(out) as reader:
        logged = [m.stamp_ns for m in reader.messages(["/lab/poses"])]
    # Paced on the remapped topic, every frame set was fused and acknowledged.
    assert len(logged) == len(stamps), log[-3000:]
    # Logged on the recording's clock (its /clock), not on today's wall clock.
    assert stamps[0] <= min(logged) and max(logged) <= stamps[-1] + 5 * 10**9
