"""`muppet3d eval` on a simulated bag: the offline pipeline scored against the bag's truth."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from muppet3d_ros.eval.bag_truth import read_bag_truth
from muppet3d_ros.sim.export import export
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


@pytest.fixture(scope="module")
def sim_bag(tmp_path_factory) -> tuple[Path, object]:
    out = tmp_path_factory.mktemp("sim")
    seq = generate(Scenario(n_animals=4, duration_s=2.0, seed=21))
    export(seq, out, images=False, detections=True)
    return out / "bag", seq


def test_bag_truth_matches_the_simulation(sim_bag) -> None:
    bag, seq = sim_bag
    truth = read_bag_truth(bag, seq.rig.names)
    np.testing.assert_array_equal(truth.stamps_ns, seq.stamps_ns)
    np.testing.assert_array_equal(truth.ids, seq.ids)
    np.testing.assert_allclose(truth.poses3d, seq.poses3d, atol=1e-12, equal_nan=True)
    in_view = np.isfinite(seq.boxes[:, 0, :, 0])
    np.testing.assert_allclose(
        truth.cameras["cam0"].boxes[in_view], seq.boxes[:, 0][in_view], atol=1e-3
    )
    # Stamps half a period off land on no frame.
    half = truth.period_ns // 2
    probe = np.array([seq.stamps_ns[3] + half - 1, seq.stamps_ns[-1] + 3 * half])
    assert truth.frame_of(probe).tolist() == [3, -1]


def test_eval_command_scores_detections_of_a_bag(sim_bag, tmp_path: Path) -> None:
    bag, _ = sim_bag
    out = tmp_path / "eval"
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "muppet3d_ros.cli",
            "eval",
            str(bag),
            "--source",
            "detections",
            "--out",
            str(out),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr[-3000:]
    assert "3D MOTA" in run.stdout
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["track3d"]["MOTA"] > 0.9
    assert metrics["pose3d"]["overall"]["median"] < 0.02  # metres
    header = (out / "tracks3d.csv").read_text().splitlines()[0]
    assert header == "frame,stamp_ns,id,keypoint,x,y,z,confidence,views"
    rows = np.loadtxt(out / "mot" / "3d.txt", delimiter=",")
    assert rows.shape[1] == 5 and rows[:, 0].min() >= 1
    assert {p.name for p in (out / "mot").iterdir()} == {
        "3d.txt",
        "cam0.txt",
        "cam1.txt",
        "cam2.txt",
        "cam3.txt",
    }
    assert "## 3D tracking" in (out / "report.md").read_text()


def test_eval_command_on_a_bag_without_truth_says_the_scores_are_left_out(tmp_path: Path) -> None:
    seq = generate(Scenario(n_animals=1, duration_s=0.2, seed=1))
    from muppet3d_ros.bag.writer import BagWriter
    from muppet3d_ros.sim.export import write_bag

    write_bag(seq, tmp_path / "bag", images=False, raw_images=False, detections=True, noise=None)
    from muppet3d_ros.bag.reader import BagReader

    with BagReader(tmp_path / "bag") as reader, BagWriter(tmp_path / "stripped") as writer:
        for name, info in reader.topics.items():
            if "ground_truth" not in name:
                writer.add_topic(name, info.msgtype)
        for m in reader.messages(exclude=[t for t in reader.topics if "ground_truth" in t]):
            writer.write_raw(m.topic, m.stamp_ns, m.data)
    run = subprocess.run(
        [
            sys.executable,
            "-m",
            "muppet3d_ros.cli",
            "eval",
            str(tmp_path / "stripped"),
            "--source",
            "detections",
            "--out",
            str(tmp_path / "o"),
        ],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 0, run.stderr
    assert "Scores left out" in (tmp_path / "o" / "report.md").read_text()


def test_an_interrupted_run_keeps_the_frames_it_processed(sim_bag) -> None:
    from muppet3d_ros.offline.pipeline import run_on_bag

    bag, seq = sim_bag

    def stop_at_ten(done: int, total: int) -> None:
        if done == 10:
            raise KeyboardInterrupt

    result = run_on_bag(bag, source="detections", progress=stop_at_ten)
    assert result.interrupted
    assert 8 <= len(result.outputs) <= 10 < seq.n_frames
