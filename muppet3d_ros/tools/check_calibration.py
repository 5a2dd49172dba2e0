"""Check a calibration file: duplicated cameras, cameras facing away, unit slips, odd intrinsics.

``muppet3d check-calibration FILE [--unit-scale S] [--trial T]`` loads ``FILE``
as the fusion node would (our YAML, an Anipose TOML or a 3D-POP directory; see
:mod:`muppet3d_ros.core.calibration`), prints every problem
:func:`~muppet3d_ros.core.calibration_health.calibration_problems` finds, one a
line, and exits 1 when any is an error, 2 when the file cannot be loaded, else 0.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from muppet3d_ros.core.calibration import CalibrationError, load_calibration
from muppet3d_ros.core.calibration_health import calibration_problems


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("file", type=Path, help="calibration: .yaml, .toml or 3D-POP directory")
    parser.add_argument(
        "--unit-scale",
        type=float,
        default=None,
        help="metres per translation unit in the file (default: the format's own)",
    )
    parser.add_argument("--trial", default=None, help="3D-POP trial, where a directory has several")


def run(args: argparse.Namespace) -> int:
    try:
        rig = load_calibration(args.file, args.unit_scale, trial=args.trial)
    except CalibrationError as exc:
        print(f"cannot load the calibration: {exc}", file=sys.stderr)
        return 2
    problems = calibration_problems(rig)
    for problem in problems:
        print(problem)
    errors = sum(p.severity == "error" for p in problems)
    warnings = len(problems) - errors
    print(
        f"{args.file}: {len(rig)} cameras ({', '.join(rig.names)}), "
        f"{errors} errors, {warnings} warnings"
    )
    return 1 if errors else 0
