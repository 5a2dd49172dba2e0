"""Training from SLEAP labels on real frames (realdata/flies-2-one-view, read with sleap-io)."""

from __future__ import annotations

import argparse
import json
import os
from pathlib import Path

import numpy as np
import pytest
import sleap_io as sio
import torch
from realdata import REALDATA

from muppet3d_ros.core.keypoints import SkeletonError, load_skeleton
from muppet3d_ros.models.factory import load_estimator
from muppet3d_ros.models.labels import (
    load_labels,
    scored_part,
    skeleton_from_labels,
    split_held_out,
)
from muppet3d_ros.models.sleap_labels import read_slp
from muppet3d_ros.models.train_fast import train
from muppet3d_ros.tools import train as train_tool

FLIES = REALDATA / "flies-2-one-view"
SLP = FLIES / "clip.slp"
FLY13 = load_skeleton("fly13")

pytestmark = pytest.mark.skipif(not SLP.is_file(), reason=f"real data not found at {FLIES}")


@pytest.fixture(scope="module")
def subset(tmp_path_factory) -> Path:
    """The first eight labelled frames in an .slp of their own, in another folder, naming
    the video where it is not: it is found beside the .slp. (Consecutive frames: reading
    them needs no seek in the video, which costs most of a second a frame.)"""
    folder = tmp_path_factory.mktemp("flies")
    labels = sio.load_slp(str(SLP))
    frames = labels.labeled_frames[:8]
    sub = sio.Labels(
        labeled_frames=frames,
        videos=labels.videos,
        skeletons=labels.skeletons,
        tracks=labels.tracks,
    )
    sub.videos[0].replace_filename("/nowhere/recordings/clip.mp4", open=False)
    sio.save_slp(sub, str(folder / "few.slp"))
    os.symlink(FLIES / "clip.mp4", folder / "clip.mp4")
    return folder / "few.slp"


def test_the_labels_skeleton_is_the_shipped_fly13() -> None:
    own = skeleton_from_labels(SLP)
    assert own.keypoints == FLY13.keypoints and own.edges == FLY13.edges
    assert {frozenset(p) for p in own.flip_pairs} == {frozenset(p) for p in FLY13.flip_pairs}
    assert len(own.flip_pairs) == 5  # wings, three leg pairs, eyes: from the L/R names


def test_frames_instances_and_tracks_of_the_real_labels() -> None:
    labels = read_slp(SLP, FLY13)
    assert len(labels.frames) == 1500 and labels.track_names == ("female", "male")
    assert [f.frame_idx for f in labels.frames] == list(range(1500))
    assert labels.skipped_instances == 0
    first = labels.frames[0]
    assert first.keypoints.shape == (2, 13, 3) and sorted(first.track_ids) == [0, 1]
    # The female's midlegL4 is not placed in frame 0: missing, not a zero.
    female = int(np.flatnonzero(first.track_ids == 0)[0])
    mid = FLY13.index["midlegL4"]
    assert first.keypoints[female, mid, 2] == 0 and np.isnan(first.keypoints[female, mid, 0])
    placed = first.keypoints[..., 2] > 0
    for box, kp, ok in zip(first.boxes, first.keypoints, placed, strict=True):
        np.testing.assert_allclose(box, [*kp[ok, :2].min(0), *kp[ok, :2].max(0)])
    image = first.read()
    assert image.shape == (1024, 1024, 3) and image.dtype == np.uint8
    # A fly is brighter than the arena around it.
    x1, y1, x2, y2 = first.boxes[0].astype(int)
    assert image[y1:y2, x1:x2].mean() > 2 * image.mean()


def test_the_video_is_found_beside_the_slp_or_the_error_says_where(subset, tmp_path) -> None:
    labels = read_slp(subset)
    assert Path(labels.frames[0].video.filename) == subset.parent / "clip.mp4"
    assert labels.frames[0].read().shape == (1024, 1024, 3)
    (tmp_path / "few.slp").write_bytes(subset.read_bytes())
    with pytest.raises(FileNotFoundError, match=r"few.slp: its video .*clip.mp4.* beside the"):
        read_slp(tmp_path / "few.slp")


def test_labels_whose_nodes_are_not_the_skeletons_are_an_error(subset) -> None:
    with pytest.raises(SkeletonError, match=r"few.slp: its nodes do not fit.*skeleton 'mouse'"):
        load_labels(subset, load_skeleton("mouse"))


def test_training_a_few_steps_on_real_frames_lowers_the_loss(subset, tmp_path) -> None:
    torch.set_num_threads(2)
    images, skeleton = load_labels(subset, FLY13)
    lines: list[str] = []
    summary = train(
        images,
        tmp_path / "run",
        epochs=5,
        batch_size=2,
        lr=5e-3,
        width=8,
        input_size=(256, 256),
        val_fraction=0.25,
        log=lines.append,
        skeleton=skeleton,
        crop_size=(128, 128),
    )
    losses = [
        float(line.split("train loss ")[1].split()[0]) for line in lines if "val loss" in line
    ]
    assert len(losses) == 5 and losses[-1] < 0.8 * losses[0]
    est = load_estimator("fast", summary["best_path"], device="cpu", score_threshold=0.0)
    assert est.skeleton == FLY13 and est.meta["crop_size"] == [128, 128]
    (det,) = est.predict([images[0].read()])
    assert det.keypoint_names == FLY13.keypoints and det.image_size == (1024, 1024)


def test_train_tool_holds_out_the_last_frames_and_scores_them(subset, tmp_path, capsys) -> None:
    parser = argparse.ArgumentParser()
    train_tool.add_arguments(parser)
    args = parser.parse_args(
        [
            "--data",
            str(subset),
            "--out",
            str(tmp_path / "run"),
            "--test-fraction",
            "0.25",
            "--epochs",
            "1",
            "--batch-size",
            "2",
            "--width",
            "8",
            "--input-size",
            "256x256",
            "--crop",
            "128x128",
            "--threads",
            "2",
        ]
    )
    assert train_tool.run(args) == 0
    log = (tmp_path / "run" / "train.log").read_text()
    assert "skeleton 'Skeleton-3': 13 keypoints, 5 left/right pairs" in log  # the labels' own
    assert "6 images to train on, the last 2 held out" in log
    assert "data: 5 training, 1 validation images" in log
    scores = json.loads((tmp_path / "run" / "test.json").read_text())
    assert scores["images"] == 2 and scores["animals"] == 4 and "pck10/head" in scores
    assert 0.0 <= scores["pck05"] <= scores["pck10"] <= 1.0
    # --evaluate scores the same held-out frames the same way.
    best = str(tmp_path / "run" / "best.pt")
    args = parser.parse_args(
        ["--evaluate", best, "--data", str(subset), "--test-fraction", "0.25", "--device", "cpu"]
    )
    capsys.readouterr()
    assert train_tool.run(args) == 0
    again = json.loads(capsys.readouterr().out)
    assert again["pck10"] == scores["pck10"] and again["images"] == 2
    # Without a test fraction every labelled frame is scored.
    assert train_tool.run(parser.parse_args(["--evaluate", best, "--data", str(subset)])) == 0
    assert json.loads(capsys.readouterr().out)["images"] == 8


def test_the_held_out_split_is_by_order() -> None:
    items = list(range(10))
    assert split_held_out(items, 0.2) == (items[:8], items[8:])
    assert split_held_out(items, 0.0) == (items, [])
    with pytest.raises(ValueError, match=r"test fraction 1.5 must be in \[0, 1\)"):
        split_held_out(items, 1.5)
    assert scored_part(items, 0.2) == items[8:] and scored_part(items, 0.0) == items
