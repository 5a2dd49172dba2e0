"""Per-view SORT scored against the SLEAP tracks of realdata/flies-2-one-view (motmetrics)."""

from __future__ import annotations

import json

import numpy as np
import pytest
import torch
from realdata import REALDATA

from muppet3d_ros.cli import main
from muppet3d_ros.core.keypoints import load_skeleton
from muppet3d_ros.eval.mot import Tracks
from muppet3d_ros.eval.tracks2d import (
    frame_gaps,
    labels_as_detections,
    run_sort,
    score_tracks,
    truth_tracks,
)
from muppet3d_ros.models.fast_pose import save_fast_pose
from muppet3d_ros.models.fast_pose_net import FastPoseNet
from muppet3d_ros.models.sleap_labels import read_slp

SLP = REALDATA / "flies-2-one-view" / "clip.slp"
FLY13 = load_skeleton("fly13")

pytestmark = pytest.mark.skipif(not SLP.is_file(), reason=f"real data not found at {SLP}")


@pytest.fixture(scope="module")
def frames():
    """The last 300 labelled frames (the held-out part of an 80/20 split)."""
    return read_slp(SLP, FLY13).frames[1200:]


def test_sort_on_the_labels_keeps_both_sleap_identities(frames) -> None:
    gt = truth_tracks(frames)
    assert len(gt) == 600 and set(gt.id) == {0, 1}
    detections = [labels_as_detections(f, FLY13) for f in frames]
    assert (detections[0].track_ids == -1).all()  # SORT gets no identity from the labels
    pred, rejected = run_sort(detections, [f.frame_idx for f in frames], FLY13)
    assert rejected == 0 and len(pred) == 600
    scores = score_tracks(gt, pred)
    print(f"SORT on the SLEAP labels, frames 1200-1499: {scores}")
    assert scores["num_gt_tracks"] == 2 and scores["IDS"] == 0
    assert scores["MOTA"] == 1.0 and scores["IDF1"] == 1.0


def test_an_identity_swap_is_counted(frames) -> None:
    gt = truth_tracks(frames)
    detections = [labels_as_detections(f, FLY13) for f in frames]
    pred, _ = run_sort(detections, [f.frame_idx for f in frames], FLY13)
    # From frame 1350 on, the two tracks trade animals.
    later = pred.frame >= 1350
    ids = np.unique(pred.id)
    assert len(ids) == 2
    swapped = np.where(later, np.where(pred.id == ids[0], ids[1], ids[0]), pred.id)
    scores = score_tracks(gt, Tracks(pred.frame, swapped, pred.data, None))
    assert scores["IDS"] == 2 and scores["MOTA"] < 1.0
    assert scores["IDF1"] == pytest.approx(0.5, abs=0.01)


def test_detections_in_another_skeleton_are_refused_and_counted(frames) -> None:
    few = frames[:5]
    detections = [labels_as_detections(f, FLY13) for f in few]
    pred, rejected = run_sort(detections, [f.frame_idx for f in few], load_skeleton("fly"))
    assert rejected == 10 and len(pred) == 0


def test_frames_out_of_order_are_an_error(frames) -> None:
    detections = [labels_as_detections(f, FLY13) for f in frames[:3]]
    with pytest.raises(ValueError, match="frame 1201 is not after the frame before it"):
        run_sort(detections, [1200, 1202, 1201], FLY13)


def test_frame_gaps() -> None:
    assert frame_gaps([3, 4, 5, 9, 10, 12]) == 2 and frame_gaps([]) == 0


def test_eval_tracks_tool_on_labels_and_a_model(tmp_path, capsys) -> None:
    torch.manual_seed(0)
    save_fast_pose(tmp_path / "w.pt", FastPoseNet(13, 8), (256, 256), None, FLY13)
    argv = ["eval-tracks", "--labels", str(SLP), "--test-fraction", "0.02", "--device", "cpu"]
    argv += ["--weights", str(tmp_path / "w.pt"), "--out", str(tmp_path / "mot")]
    assert main(argv) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == 30 and result["first_frame"] == 1470 and result["frame_gaps"] == 0
    assert result["labels"]["IDS"] == 0 and result["labels"]["MOTA"] == 1.0
    assert set(result["model"]) >= {"MOTA", "IDF1", "IDS", "rejected_detections"}
    assert {p.name for p in (tmp_path / "mot").iterdir()} == {"gt.txt", "labels.txt", "model.txt"}
    # Without a test fraction, every frame: the labels are tracked as SLEAP tracked them.
    assert main(["eval-tracks", "--labels", str(SLP)]) == 0
    result = json.loads(capsys.readouterr().out)
    assert result["frames"] == 1500 and result["gt_rows"] == 3000
    assert result["labels"]["IDS"] == 0 and result["labels"]["IDF1"] == 1.0
    assert main(["eval-tracks", "--labels", str(SLP), "--skeleton", "mouse"]) == 2
    assert "its nodes do not fit" in capsys.readouterr().err
