"""Score per-view SORT tracking against a SLEAP project's tracks (MOTA, IDF1, ID switches).

Examples::

    muppet3d eval-tracks --labels clip.slp                      # the labels, track ids removed
    muppet3d eval-tracks --labels clip.slp --weights runs/flies/best.pt --test-fraction 0.2

SORT runs on the labels' own instances with their track numbers removed and,
with ``--weights``, on a fast pose model's detections of the same frames; both
are scored against the labels' tracks (:mod:`muppet3d_ros.eval.tracks2d`).
``--test-fraction`` keeps only the last part of the labelled frames (the frames
``muppet3d train --test-fraction`` held out). Prints one JSON object; ``--out``
also writes the truth and each run as MOTChallenge files.
"""

from __future__ import annotations

import argparse
import itertools
import json
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--labels", required=True, help="SLEAP labels (.slp) with tracks")
    parser.add_argument("--weights", help="fast pose checkpoint whose detections are tracked too")
    parser.add_argument(
        "--skeleton",
        help="skeleton name or YAML file (default: the checkpoint's, else the labels')",
    )
    parser.add_argument(
        "--test-fraction", type=float, default=0.0, help="score only the last FRACTION of frames"
    )
    parser.add_argument("--max-age", type=int, default=10, help="SORT max_age (frames)")
    parser.add_argument("--min-hits", type=int, default=3, help="SORT min_hits (frames)")
    parser.add_argument("--iou-threshold", type=float, default=0.3, help="SORT IoU gate")
    parser.add_argument("--score-threshold", type=float, default=0.3, help="model detections")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda")
    parser.add_argument("--flip-test", action="store_true", help="model: average with the mirror")
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--out", help="folder for gt.txt, labels.txt and model.txt (MOT files)")


def run(args: argparse.Namespace) -> int:
    from ..core.sort import SortConfig
    from ..eval.mot import write_mot2d
    from ..eval.tracks2d import (
        frame_gaps,
        labels_as_detections,
        run_sort,
        score_tracks,
        truth_tracks,
    )
    from ..models.base import WeightsError, as_skeleton
    from ..models.factory import load_estimator
    from ..models.labels import scored_part
    from ..models.sleap_labels import read_slp

    try:
        config = SortConfig(args.max_age, args.min_hits, args.iou_threshold)
        est = None
        if args.weights:
            if args.threads:
                import torch

                torch.set_num_threads(args.threads)
            est = load_estimator(
                "fast",
                args.weights,
                device=args.device,
                score_threshold=args.score_threshold,
                flip_test=args.flip_test,
                skeleton=args.skeleton,
            )
        skeleton = est.skeleton if est else (as_skeleton(args.skeleton) if args.skeleton else None)
        labels = read_slp(args.labels, skeleton)
        videos = {id(f.video) for f in labels.frames}
        if len(videos) != 1:
            raise ValueError(
                f"{args.labels}: labelled frames of {len(videos)} videos; tracking is scored "
                "per video, give an .slp of one"
            )
        frames = scored_part(labels.frames, args.test_fraction)
    except (OSError, ValueError, WeightsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    skeleton = labels.skeleton
    index = [f.frame_idx for f in frames]
    gt = truth_tracks(frames)
    runs = {"labels": [labels_as_detections(f, skeleton) for f in frames]}
    if est is not None:
        detections = []
        it = iter(frames)
        while batch := list(itertools.islice(it, 8)):
            detections += est.predict([f.read() for f in batch])
        runs["model"] = detections
    result: dict[str, object] = {
        "labels_file": str(args.labels),
        "frames": len(frames),
        "first_frame": index[0] if index else None,
        "frame_gaps": frame_gaps(index),
        "gt_rows": len(gt),
        "skipped_instances": labels.skipped_instances,
        "sort": {
            "max_age": config.max_age,
            "min_hits": config.min_hits,
            "iou": config.iou_threshold,
        },
    }
    out = Path(args.out) if args.out else None
    if out:
        out.mkdir(parents=True, exist_ok=True)
        write_mot2d(out / "gt.txt", gt)
    for name, detections in runs.items():
        tracks, rejected = run_sort(detections, index, skeleton, config)
        result[name] = {**score_tracks(gt, tracks), "rejected_detections": rejected}
        if out:
            write_mot2d(out / f"{name}.txt", tracks)
    print(json.dumps(result, indent=1))
    return 0
