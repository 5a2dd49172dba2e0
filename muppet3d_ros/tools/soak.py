"""Soak the detection graph: a long simulated stream at a fixed rate; memory and latency growth.

Example (an hour of frames at 30 Hz; ``--minutes 5`` for a short run)::

    ROS_DOMAIN_ID=65 muppet3d soak --minutes 60 --rate 30 --out soak_run

Starts one tracker per camera and the fusion node as processes, publishes a
looped simulated clip (stamped with the wall clock) into them and prints each
node's resident memory at the start and the end with its slope in MB per 10
minutes, and the median end-to-end latency of the first and the last decile
of the run. ``--json`` also writes the figures to a file.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
from pathlib import Path

from muppet3d_ros.soak import soak


def add_arguments(parser: argparse.ArgumentParser) -> None:
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--minutes", type=float, default=None, help="length at --rate (default 60)")
    length.add_argument("--frames", type=int, default=None, help="frame sets to publish")
    parser.add_argument("--rate", type=float, default=30.0, help="frame sets per second (30)")
    parser.add_argument("--animals", type=int, default=10, help="simulated birds (10)")
    parser.add_argument("--clip", type=float, default=60.0, help="simulated clip length, s (60)")
    parser.add_argument("--sample", type=float, default=10.0, help="RSS sample period, s (10)")
    parser.add_argument("--out", type=Path, default=None, help="work dir for node logs (temp)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")


def run(args: argparse.Namespace) -> int:
    if args.rate <= 0 or args.clip <= 0 or args.sample <= 0:
        print("--rate, --clip and --sample must be > 0", file=sys.stderr)
        return 2
    frames = args.frames or round((args.minutes or 60.0) * 60.0 * args.rate)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.out or Path(tmp)
        report = soak(
            work,
            frames,
            rate_hz=args.rate,
            n_animals=args.animals,
            clip_s=args.clip,
            sample_period_s=args.sample,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
        )
    print(
        f"{report.frames} frame sets in {report.seconds:.0f} s ({report.rate_hz:.1f} Hz), "
        f"{report.poses_received} pose messages received"
    )
    print("\n| node | RSS start (MB) | RSS end (MB) | slope (MB / 10 min) |")
    print("|---|---|---|---|")
    for node, (start, end, slope) in report.rss_mb.items():
        print(f"| {node} | {start:.1f} | {end:.1f} | {slope:+.2f} |")
    first, last = report.latency_ms
    print(f"\nlatency median, first decile {first:.1f} ms, last decile {last:.1f} ms")
    print(f"exit codes {report.exit_codes}")
    if args.json:
        args.json.write_text(json.dumps(dataclasses.asdict(report), indent=2) + "\n")
    return 0 if set(report.exit_codes.values()) == {0} else 1
