"""Run the whole graph on the bundled sample bag (or another) and write a report with pictures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from muppet3d_ros.graph import share_dir


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bag", type=Path, default=share_dir() / "bags" / "sample" / "bag", help="bag to replay"
    )
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory")
    parser.add_argument(
        "--rate",
        type=float,
        default=0.2,
        help="replay speed; below 1 so the CPU pose model sees most frames (default 0.2)",
    )
    parser.add_argument(
        "--mode",
        choices=("reassociate", "first_frame"),
        default="",
        help="identity mode (default: config/fusion.yaml's)",
    )
    parser.add_argument("--raw-images", action="store_true", help="play image_raw, not compressed")
    parser.add_argument("--weights", default="", help="pose model weights (default: shipped)")


def run(args: argparse.Namespace) -> int:
    from muppet3d_ros.demo import run_demo

    if not args.bag.exists():
        print(
            f"muppet3d demo: no bag at {args.bag}; pass --bag (see bags/README.md)", file=sys.stderr
        )
        return 2
    try:
        return run_demo(args.bag, args.out, args.rate, args.mode, not args.raw_images, args.weights)
    except RuntimeError as exc:
        print(f"muppet3d demo: {exc}", file=sys.stderr)
        return 1
