"""Run the whole graph on the bundled sample bag (or another) and write a report with pictures."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from muppet3d_ros.core.identity import MODES
from muppet3d_ros.graph import share_dir


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bag", type=Path, default=share_dir() / "bags" / "sample" / "bag", help="bag to replay"
    )
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory")
    parser.add_argument(
        "--rate",
        type=float,
        default=1.0,
        help="replay speed (default 1: recorded timing, slower where the graph cannot keep up)",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="replay at --rate whatever the graph manages: the pose node sheds whole frame sets "
        "(default: paced, every frame set is fused)",
    )
    parser.add_argument(
        "--processes",
        choices=("one", "many"),
        default="one",
        help="one: every node in one graph_node process (default, faster here); many: one "
        "process per node",
    )
    parser.add_argument(
        "--mode",
        choices=MODES,
        default="",
        help="identity mode (default: config/fusion.yaml's)",
    )
    parser.add_argument("--raw-images", action="store_true", help="play image_raw, not compressed")
    parser.add_argument("--weights", default="", help="pose model weights (default: shipped)")


def run(args: argparse.Namespace) -> int:
    from muppet3d_ros.demo import DemoOptions, run_demo

    if not args.bag.exists():
        print(
            f"muppet3d demo: no bag at {args.bag}; pass --bag (see bags/README.md)", file=sys.stderr
        )
        return 2
    try:
        opts = DemoOptions(
            rate=args.rate,
            mode=args.mode,
            compressed=not args.raw_images,
            weights=args.weights,
            one_process=args.processes == "one",
            paced=not args.realtime,
        )
        return run_demo(args.bag, args.out, opts)
    except RuntimeError as exc:
        print(f"muppet3d demo: {exc}", file=sys.stderr)
        return 1
