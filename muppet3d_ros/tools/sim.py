"""Simulate a multi-camera pigeon loft: calibration, ground truth and a rosbag2 bag.

Example (the sample bag)::

    muppet3d sim --out bags/sample --animals 10 --duration 10 --detections

writes ``calibration.{yaml,toml}``, ``ground_truth.npz``, MOT ground truth under
``gt/`` and the bag under ``bag/`` (see :mod:`muppet3d_ros.sim.export` for the
topics). ``--pop3d DIR`` also writes the sequence in the 3D-POP layout.

A known group whose members hide for a while and come back elsewhere::

    muppet3d sim --out /tmp/group --duration 60 --detections --absent 2:8:22 --absent 5:30:45

A rig without a common trigger (shutters a few ms apart, jittering stamps)::

    muppet3d sim --out /tmp/free --detections --shutter-offsets -6,0,4,9 --stamp-jitter 1.5
"""

from __future__ import annotations

import argparse
import re
import sys
import time
from pathlib import Path

from muppet3d_ros.sim.export import JPEG_QUALITY, export, export_pop3d
from muppet3d_ros.sim.noise import CONFIDENCE_MODES, DetectionNoise
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


def _window(kind: str, first: type):
    """Parser of ``WHO:START:END`` (END may be ``inf``): --enter, --absent, --dropout."""

    def parse(text: str) -> tuple:
        parts = text.split(":")
        try:
            if len(parts) != 3:
                raise ValueError
            return first(parts[0]), float(parts[1]), float(parts[2])
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"--{kind} {text!r}: expected {'ID' if first is int else 'CAM'}:START:END "
                "in seconds, e.g. " + ("3:2.5:inf" if first is int else "cam1:4:6")
            ) from None

    return parse


def _milliseconds(text: str) -> list[float]:
    """Parser of ``--shutter-offsets``: comma-separated milliseconds, returned in seconds."""
    try:
        return [float(v) * 1e-3 for v in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"--shutter-offsets {text!r}: expected milliseconds per camera, e.g. -6,0,4,9"
        ) from None


def add_arguments(parser: argparse.ArgumentParser) -> None:
    # argparse before Python 3.13 takes "--shutter-offsets -6,0,4,9" for an unknown
    # option; its own matcher since 3.13 accepts a value starting "-<digit>".
    parser._negative_number_matcher = re.compile(r"^-\.?\d")
    parser.add_argument("--out", type=Path, required=True, help="output directory (created)")
    parser.add_argument("--animals", type=int, default=10, help="number of pigeons (ids 1..N)")
    parser.add_argument("--duration", type=float, default=10.0, help="seconds")
    parser.add_argument("--fps", type=float, default=30.0)
    parser.add_argument("--cameras", type=int, default=4)
    parser.add_argument("--width", type=int, default=640)
    parser.add_argument("--height", type=int, default=360)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--crowding", type=float, default=1.0, help=">1 shrinks the usable floor")
    parser.add_argument(
        "--shutter-offsets",
        type=_milliseconds,
        default=[],
        metavar="MS,MS,...",
        help="per camera, when its shutter opens after the nominal frame instant, ms "
        "(free-running cameras, e.g. -6,0,4,9); each view shows the birds at that instant",
    )
    parser.add_argument(
        "--stamp-jitter",
        type=float,
        default=0.0,
        metavar="MS",
        help="standard deviation of Gaussian header-stamp jitter per camera frame, ms",
    )
    parser.add_argument(
        "--enter",
        action="append",
        default=[],
        type=_window("enter", int),
        metavar="ID:START:END",
        help="animal ID is present only from START to END seconds (repeatable)",
    )
    parser.add_argument(
        "--absent",
        action="append",
        default=[],
        type=_window("absent", int),
        metavar="ID:START:END",
        help="animal ID is out of every camera's sight from START to END seconds and comes "
        "back where it walked meanwhile (repeatable)",
    )
    parser.add_argument(
        "--dropout",
        action="append",
        default=[],
        type=_window("dropout", str),
        metavar="CAM:START:END",
        help="camera CAM delivers nothing from START to END seconds (repeatable)",
    )
    parser.add_argument("--raw-images", action="store_true", help="sensor_msgs/Image bgr8")
    parser.add_argument(
        "--jpeg-quality", type=int, default=JPEG_QUALITY, help="JPEG quality of compressed images"
    )
    parser.add_argument("--no-images", action="store_true", help="no image topics")
    parser.add_argument("--no-bag", action="store_true", help="calibration and GT files only")
    parser.add_argument(
        "--detections", action="store_true", help="add /<cam>/detections from the noise model"
    )
    parser.add_argument(
        "--confidence",
        choices=CONFIDENCE_MODES,
        default="visibility",
        help="what the simulated detector's keypoint confidence follows: visibility "
        "(hidden keypoints low but well placed) or error (low means badly placed)",
    )
    parser.add_argument("--pop3d", type=Path, help="also write the 3D-POP layout under this root")


def run(args: argparse.Namespace) -> int:
    try:
        scenario = Scenario(
            n_animals=args.animals,
            duration_s=args.duration,
            fps=args.fps,
            n_cameras=args.cameras,
            width=args.width,
            height=args.height,
            seed=args.seed,
            entries=list(args.enter),
            absences=list(args.absent),
            dropouts=list(args.dropout),
            crowding=args.crowding,
            shutter_offsets_s=list(args.shutter_offsets),
            stamp_jitter_s=args.stamp_jitter * 1e-3,
        )
    except ValueError as exc:
        print(f"muppet3d sim: {exc}", file=sys.stderr)
        return 2
    if (args.out / "bag").exists() and not args.no_bag:
        print(
            f"muppet3d sim: {args.out / 'bag'} exists; remove it or pick another --out",
            file=sys.stderr,
        )
        return 2
    t0 = time.perf_counter()
    seq = generate(scenario)
    t1 = time.perf_counter()
    counts = export(
        seq,
        args.out,
        bag=not args.no_bag,
        images=not args.no_images,
        raw_images=args.raw_images,
        detections=args.detections,
        noise=DetectionNoise(confidence=args.confidence),
        jpeg_quality=args.jpeg_quality,
    )
    t2 = time.perf_counter()
    if args.pop3d:
        export_pop3d(seq, args.pop3d)
    n_img = int(seq.camera_active.sum()) if not (args.no_images or args.no_bag) else 0
    per = f", {1000 * (t2 - t1) / n_img:.1f} ms per image" if n_img else ""
    print(
        f"simulated {seq.n_frames} frames x {len(seq.rig)} cameras x {len(seq.ids)} animals: "
        f"motion+GT {t1 - t0:.2f} s, export {t2 - t1:.2f} s ({n_img} images{per}), "
        f"total {t2 - t0:.2f} s"
    )
    for topic, n in sorted(counts.items()):
        print(f"  {topic}: {n}")
    return 0
