"""Export fused 3D poses for a lab's own analysis: a CSV table and/or NWB (ndx-pose).

``muppet3d export POSES [--csv OUT.csv] [--nwb OUT.nwb] [--skeleton NAME_OR_FILE]``

POSES is a bag holding ``/muppet3d/poses`` (the fusion node's output,
recorded; ``--topic`` for another) or the offline pipeline's ``tracks3d.csv``
(or the ``muppet3d eval --out`` folder holding it). The CSV has one row per
frame and identity (:mod:`muppet3d_ros.io.poses_csv`); the NWB file one
PoseEstimation per identity with a series per keypoint, in metres
(:mod:`muppet3d_ros.io.poses_nwb`). The skeleton is by default the shipped one
whose keypoints the poses name.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from muppet3d_ros.eval.recorded import POSES_TOPIC
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.poses import load_poses
from muppet3d_ros.io.poses_csv import write_poses_csv
from muppet3d_ros.io.poses_nwb import write_poses_nwb


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("poses", type=Path, help="bag with /muppet3d/poses, or tracks3d.csv")
    parser.add_argument("--csv", type=Path, help="CSV table to write")
    parser.add_argument("--nwb", type=Path, help="NWB file to write")
    parser.add_argument(
        "--skeleton",
        default=None,
        help="shipped skeleton name or skeleton YAML (default: the shipped skeleton whose "
        "keypoints the poses name)",
    )
    parser.add_argument("--topic", default=POSES_TOPIC, help=f"poses topic (default {POSES_TOPIC})")


def run(args: argparse.Namespace) -> int:
    if args.csv is None and args.nwb is None:
        print("error: nothing to write; give --csv OUT.csv and/or --nwb OUT.nwb", file=sys.stderr)
        return 2
    try:
        rows, skeleton = load_poses(args.poses, args.skeleton, args.topic)
        animals = len(set(rows.ids.tolist()))
        frames = len(set(rows.stamps_ns.tolist()))
        print(
            f"{args.poses}: {len(rows)} poses of {animals} animals in {frames} frames, "
            f"skeleton {skeleton.name!r}"
        )
        if args.csv is not None:
            write_poses_csv(rows, args.csv)
            print(f"wrote {args.csv}")
        if args.nwb is not None:
            write_poses_nwb(rows, skeleton, args.nwb)
            print(f"wrote {args.nwb}")
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    return 0
