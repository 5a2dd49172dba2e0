"""graph_node: the whole graph in one process, fed from the sample bag's images, paced.

Its nodes keep their names and namespaces in the ROS graph, everything it
publishes is on DDS for other processes (a recorder here records a topic the
pose node hands to its tracker in memory), every frame set is fused in paced
replay, and the 3D output is the offline pipeline's on the same images.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from muppet3d_ros.bag.reader import BagReader
from muppet3d_ros.eval.recorded import read_recorded_poses
from muppet3d_ros.live.graph import LocalGraph, NodeSpec
from muppet3d_ros.models.factory import load_estimator
from muppet3d_ros.offline.pipeline import run_on_bag

ROOT = Path(__file__).resolve().parents[1]
BAG = ROOT / "bags" / "sample" / "bag"
CAMERAS = ["cam0", "cam1", "cam2", "cam3"]
NAMES = [
    "/graph_node",
    "/pose_node",
    "/fusion_node",
    "/bag_recorder",
    *[f"/{c}/tracker_node" for c in CAMERAS],
]


@pytest.fixture(scope="module")
def run(tmp_path_factory) -> tuple[Path, dict[str, int], LocalGraph]:
    out = tmp_path_factory.mktemp("graph_node")
    graph = LocalGraph(out / "logs", {"ROS_DOMAIN_ID": os.environ["ROS_DOMAIN_ID"]})
    spec = NodeSpec(
        "graph_node",
        "graph_node",
        params={
            "cameras": CAMERAS,
            "bag": str(BAG),
            "rate": 2.0,
            "paced": True,
            "record": str(out / "rec"),
            "record_topics": ["/muppet3d/poses", "/cam0/detections"],
        },
    )
    proc = graph.start(spec)
    try:
        missing = graph.wait_joined(NAMES, timeout=120)
        code = proc.wait(timeout=600)
    finally:
        codes = graph.stop_all()
    assert not missing, (missing, graph.log_text("/graph_node")[-3000:])
    assert code == 0, graph.failure_report(codes)
    with BagReader(out / "rec") as reader:
        counts = {t: i.message_count for t, i in reader.topics.items()}
    return out / "rec", counts, graph


def test_every_frame_set_is_fused_and_topics_reach_other_processes(run) -> None:
    rec, counts, graph = run
    with BagReader(BAG) as reader:
        frames = reader.topics["/cam0/image_raw/compressed"].message_count
    assert counts["/muppet3d/poses"] == frames, counts
    # Handed over in memory to the tracker, and still published for the recorder.
    assert counts["/cam0/detections"] == frames, counts
    log = graph.log_text("/graph_node")
    assert f"graph drained after the bag: {frames} frame sets fused" in log
    assert "0 pace timeouts" in log
    # Nodes fed in memory report their link matched: the player need not time out.
    assert "timed out" not in log, log
    assert sum(p.frame_sets_shed for p in read_recorded_poses(rec)) == 0


def test_one_process_output_equals_the_offline_pipeline(run) -> None:
    rec, _, _ = run
    offline = {
        o.stamp_ns: o
        for o in run_on_bag(BAG, source="images", estimator=load_estimator("fast")).outputs
    }
    recorded = read_recorded_poses(rec)
    same = 0
    for live in recorded:
        off = offline[live.stamp_ns]
        if np.array_equal(live.ids, off.ids):
            # Batches of the same four images, float32 detections as on the wire.
            np.testing.assert_allclose(live.keypoints, off.keypoints, atol=1e-4, equal_nan=True)
            same += 1
    assert same >= 0.95 * len(offline), (same, len(offline))
