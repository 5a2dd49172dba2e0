"""Score 3D tracks against a 3D-POP sequence: pose accuracy and tracking metrics, with a report.

Predictions are a ``tracks3d.csv`` (``frame,stamp_ns,id,keypoint,x,y,z,confidence,views``,
metres, world frame) whose ``frame`` column holds the sequence's frame numbers.
Writes ``metrics.json``, ``report.md`` and plots into ``--out``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from muppet3d_ros.core.calibration import CalibrationError
from muppet3d_ros.eval.mot import GATE_3D_M
from muppet3d_ros.eval.pop3d import Pop3DError, load_sequence
from muppet3d_ros.eval.report import evaluate, read_tracks3d_csv


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("sequence", type=Path, help="3D-POP sequence directory")
    parser.add_argument("--pred", type=Path, required=True, help="predicted tracks3d.csv")
    parser.add_argument("--out", type=Path, required=True, help="report directory")
    parser.add_argument(
        "--match",
        choices=("assignment", "identity"),
        default="assignment",
        help="pair predicted and GT animals per frame optimally, or by global ID",
    )
    parser.add_argument(
        "--gate-mm", type=float, default=1000 * GATE_3D_M, help="3D tracking gate (mm)"
    )


def run(args: argparse.Namespace) -> int:
    try:
        seq = load_sequence(args.sequence)
        pred = read_tracks3d_csv(args.pred)
    except (Pop3DError, CalibrationError, ValueError, FileNotFoundError) as exc:
        print(f"muppet3d eval: {exc}", file=sys.stderr)
        return 2
    # Place predictions on the GT frames; frames only one side has count as misses or
    # false positives through the NaN / -1 slots.
    pos = np.searchsorted(seq.frames, pred.frames)
    on_gt = (pos < len(seq.frames)) & (
        seq.frames[np.minimum(pos, len(seq.frames) - 1)] == pred.frames
    )
    outside = int((~on_gt).sum())
    if outside:
        print(
            f"muppet3d eval: {outside} predicted frames are not in the sequence; ignored",
            file=sys.stderr,
        )
    F, M = len(seq.frames), pred.ids.shape[1]
    kp = np.full((F, M, *pred.keypoints.shape[2:]), np.nan)
    ids = np.full((F, M), -1, dtype=np.int64)
    kp[pos[on_gt]] = pred.keypoints[on_gt]
    ids[pos[on_gt]] = pred.ids[on_gt]
    metrics = evaluate(
        args.out,
        gt3d=seq.keypoints3d,
        gt_ids=np.arange(len(seq.subjects)),
        pred3d=kp,
        pred_ids=ids,
        frames=seq.frames,
        match=args.match,
        num_animals=seq.num_individuals,
        gate=args.gate_mm / 1000,
        meta={"sequence": seq.path.name, "predictions": str(args.pred)},
    )
    o, t = metrics["pose3d"]["overall"], metrics["track3d"]
    print(
        f"RMSE {1000 * o['rmse']:.1f} mm, median {1000 * o['median']:.1f} mm, "
        f"PCK05 {100 * o['pck05']:.1f} %, PCK10 {100 * o['pck10']:.1f} %; "
        f"3D MOTA {t['MOTA']:.3f}, IDS {t['IDS']}, HOTA {t['HOTA']:.3f} -> {args.out}/report.md"
    )
    return 0
