# ruff: noqa: N999  (the CLI names each subcommand after its module, and this one is "import")
"""Import another lab's recording (Anipose/SLEAP/DeepLabCut session, DeepFly3D) as a bag.

``muppet3d import SESSION --out BAG [--skeleton NAME_OR_FILE] [--no-images] [--fps F]``

SESSION is an Anipose-style folder (``calibration.toml`` and one folder per
camera with its video and SLEAP ``.slp``/``.analysis.h5`` or DeepLabCut
``.h5``/``.csv`` predictions) or a DeepFly3D recording (images with
``df3d_result*.pkl``). BAG gets the rig calibration, ``/tf_static``, the
images as JPEG and the predictions as ``/<cam>/detections`` (see
:mod:`muppet3d_ros.io.session_bag`), ready for ``muppet3d eval BAG --source
detections`` or the node graph. The skeleton is by default the shipped one
whose keypoints the predictions name (DeepFly3D: ``fly``).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from muppet3d_ros.bag.messages import JPEG_QUALITY
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.session import load_session
from muppet3d_ros.io.session_bag import write_session_bag


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("session", type=Path, help="session folder (Anipose-style or DeepFly3D)")
    parser.add_argument("--out", type=Path, required=True, help="bag directory to create")
    parser.add_argument(
        "--skeleton",
        default=None,
        help="shipped skeleton name or skeleton YAML (default: the shipped skeleton whose "
        "keypoints the predictions name; DeepFly3D: fly)",
    )
    parser.add_argument("--no-images", action="store_true", help="leave the images out")
    parser.add_argument("--fps", type=float, default=None, help="frame rate (default: the videos')")
    parser.add_argument(
        "--max-frames", type=int, default=None, help="import only the first N frames"
    )
    parser.add_argument(
        "--jpeg-quality",
        type=int,
        default=JPEG_QUALITY,
        help=f"JPEG quality of video frames (default {JPEG_QUALITY})",
    )


def run(args: argparse.Namespace) -> int:
    if args.out.exists():
        print(f"error: {args.out} exists; give a new bag directory", file=sys.stderr)
        return 2
    start = time.perf_counter()
    try:
        session = load_session(args.session, args.skeleton, args.fps)
        loaded = time.perf_counter()
        total = session.frame_count if args.max_frames is None else args.max_frames
        print(
            f"{session.source}: {session.layout}, skeleton {session.skeleton.name!r} "
            f"({session.skeleton.num_keypoints} keypoints), cameras {session.rig.names}, "
            f"{session.frame_count} frames at {session.fps:g} fps (from {session.fps_from})"
        )
        counts = write_session_bag(
            session,
            args.out,
            images=not args.no_images,
            max_frames=total,
            jpeg_quality=args.jpeg_quality,
        )
    except InputError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    done = time.perf_counter()
    for topic, n in counts.items():
        print(f"  {topic}: {n}")
    print(
        f"wrote {args.out}: {sum(counts.values())} messages; read {loaded - start:.2f} s, "
        f"wrote {done - loaded:.2f} s"
    )
    return 0
