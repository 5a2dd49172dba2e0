"""muppet3d eval on a plain recording (no ground truth): outputs and a report without scores."""

from __future__ import annotations

import json
import subprocess
import sys

from muppet3d_ros.bag.reader import BagReader
from muppet3d_ros.bag.writer import BagWriter

SAMPLE = "bags/sample/bag"
SECONDS = 1.5


def _plain_copy(path):
    """The sample bag as a lab would record it: no ground-truth topics, the first seconds."""
    with BagReader(SAMPLE) as bag, BagWriter(path) as out:
        keep = [t for t in bag.topics if "ground_truth" not in t]
        for topic in keep:
            info = bag.topics[topic]
            out.add_topic(topic, info.msgtype, qos=info.qos)
        start = None
        for m in bag.messages(keep):
            start = m.stamp_ns if start is None else start
            if m.stamp_ns - start > SECONDS * 1e9:
                break
            out.write_raw(m.topic, m.stamp_ns, m.data)


def test_eval_without_ground_truth_writes_tracks_and_a_report_without_scores(tmp_path):
    _plain_copy(tmp_path / "bag")
    args = [str(tmp_path / "bag"), "--out", str(tmp_path / "out"), "--source", "detections"]
    run = subprocess.run(
        [sys.executable, "-m", "muppet3d_ros.cli", "eval", *args],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-2000:]
    out = tmp_path / "out"
    assert "not computed" in run.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert "MOTA" in metrics["scores"] and "pose3d" not in metrics
    assert metrics["identities"]["count"] >= 1
    assert metrics["reprojection_error_px"]["median"] < 10
    assert metrics["views_per_keypoint"]["histogram"]
    assert set(metrics["tracks2d"]) == {"cam0", "cam1", "cam2", "cam3"}
    assert (out / "tracks3d.csv").read_text().count("\n") > 10
    assert (out / "mot" / "3d.txt").stat().st_size and (out / "mot" / "cam0.txt").stat().st_size
    report = (out / "report.md").read_text()
    assert "Scores left out" in report and "## Identities" in report
