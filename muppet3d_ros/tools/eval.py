"""Evaluate the pipeline on a bag with ground truth or a 3D-POP sequence: pose and tracking metrics.

Inputs:
  a rosbag2 bag with images      --source images (the full pipeline, pose model included)
  a rosbag2 bag with detections  --source detections (pose stage skipped: tracking and
                                 fusion on any detector's recorded output)
  a 3D-POP sequence directory    pose model on its videos, or --pred tracks3d.csv to
                                 score tracks made elsewhere
Writes tracks3d.csv, mot/, metrics.json, report.md and plots into --out. A bag
without /ground_truth/poses (a lab's own recording, e.g. made by `muppet3d import`)
gets tracks3d.csv, mot/ and a report of what is known without truth (identities
and their frames, views per keypoint, reprojection errors per camera, bone-length
spread per skeleton edge, the fusion's camera consistency check, and with
--reference the distance to another tool's 3D of the same recording); the scores
are left out and the report says so.

--skeleton names the animals' keypoint layout (a shipped skeleton or a skeleton
YAML); the detections' keypoints are taken by the names they carry. A bag with
ground truth is the simulator's: its world frame (z up, floor at 0) is passed to
the fusion, not estimated.

    muppet3d eval mouse_bag --source detections --skeleton mouse --out out/mouse \
        --reference ../shared/realdata/mouse-4cam/points3d.h5
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

from muppet3d_ros.bag.reader import BagError
from muppet3d_ros.core.calibration import CalibrationError
from muppet3d_ros.core.identity import DEPRECATED_MODES, MODES
from muppet3d_ros.core.keypoints import (
    PIGEON,
    Skeleton,
    SkeletonError,
    load_skeleton,
    shipped_skeleton_with,
    shipped_skeletons,
)
from muppet3d_ros.core.paper_sort import RAW_SCORE_FLOOR
from muppet3d_ros.eval.mot import GATE_3D_M
from muppet3d_ros.eval.pop3d import Pop3DError, load_sequence
from muppet3d_ros.eval.reference3d import DEFAULT_UNIT_SCALE, ReferenceFileError, load_reference
from muppet3d_ros.eval.report import evaluate, read_tracks3d_csv
from muppet3d_ros.models.base import WeightsError
from muppet3d_ros.models.factory import KINDS


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("input", type=Path, help="bag directory / .mcap, or 3D-POP sequence dir")
    parser.add_argument("--out", type=Path, required=True, help="report directory")
    parser.add_argument(
        "--source",
        choices=("images", "detections"),
        default="images",
        help="for a bag: run the pose model on its images, or use its detections topics",
    )
    parser.add_argument(
        "--mode",
        choices=(*MODES, *DEPRECATED_MODES),
        default=None,
        help="identity mode (default: config/fusion.yaml's); paper: the 3D-MuPPET code's "
        "matching and triangulation (first_frame: old name of cluster_once)",
    )
    parser.add_argument(
        "--animals",
        type=int,
        default=0,
        help="number of animals: a known group, whose identities come back after an absence "
        "(default: unknown); --mode paper needs it (default there: the ground truth's)",
    )
    parser.add_argument(
        "--skeleton",
        help=f"keypoint layout: one of {shipped_skeletons()} or a skeleton YAML (default: "
        "with --source detections, the shipped one whose keypoints the bag's detections "
        "name; else pigeon)",
    )
    parser.add_argument(
        "--reference",
        type=Path,
        help="bag without ground truth: another tool's 3D of the recording to compare with "
        "(Anipose points3d.h5, DeepFly3D df3d_result.pkl), keypoints in the skeleton's order",
    )
    parser.add_argument(
        "--reference-unit-scale",
        type=float,
        default=DEFAULT_UNIT_SCALE,
        help="metres per unit of --reference (default 0.001: millimetres, the unit of both "
        "tools unless the calibration's [metadata] unit_scale says otherwise)",
    )
    parser.add_argument("--model", choices=KINDS, default="fast", help="pose model")
    parser.add_argument("--weights", default="", help="pose weights (default: shipped)")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda")
    parser.add_argument(
        "--flip-test",
        action="store_true",
        help="also run the pose model on each image's mirror and average the two "
        "(twice the model's work, more accurate keypoints)",
    )
    parser.add_argument("--pred", type=Path, help="3D-POP only: score this tracks3d.csv")
    parser.add_argument("--max-frames", type=int, help="3D-POP only: stop after this many")
    parser.add_argument(
        "--match",
        choices=("assignment", "identity"),
        default="assignment",
        help="pair predicted and GT animals per frame optimally, or by global ID",
    )
    parser.add_argument(
        "--gate-mm", type=float, default=1000 * GATE_3D_M, help="3D tracking gate (mm)"
    )
    parser.add_argument(
        "--start-frame",
        type=int,
        default=0,
        help="bag only: leave the frames before this out of the run and the scores, as the "
        "3D-MuPPET authors restarted a sequence where their method failed (labelled in the "
        "report)",
    )
    parser.add_argument(
        "--every",
        type=int,
        default=1,
        metavar="K",
        help="bag only: keep every K-th capture and score those, as a pose node shedding "
        "whole captures under load hands them on (default 1: all)",
    )


def _is_bag(path: Path) -> bool:
    return path.suffix == ".mcap" or (path / "metadata.yaml").exists() or any(path.glob("*.mcap"))


def _has_truth(bag: Path) -> bool:
    from muppet3d_ros.bag.reader import BagReader

    with BagReader(bag) as reader:
        return "/ground_truth/poses" in reader.topics


def _fmt(value: float | None, scale: float = 1.0) -> str:
    return "-" if value is None else f"{scale * value:.2f}"


def _print_no_truth(summary: dict, out: Path) -> None:
    ids, reproj = summary["identities"], summary["reprojection_error_px"]
    per_camera = summary["reprojection_error_px_per_camera"]
    cams = ", ".join(f"{cam} {_fmt(v['median'])}" for cam, v in per_camera.items())
    print(
        f"{summary['frame_sets']} frame sets, {ids['count']} identities, reprojection error "
        f"median {_fmt(reproj['median'])} px (per camera: {cams})"
    )
    consistency = summary["camera_consistency"]
    if consistency is not None:
        flagged = [c for c, h in consistency["cameras"].items() if h.get("flagged")]
        print(f"cameras flagged as inconsistent: {', '.join(flagged) or 'none'}")
    if "reference" in summary:
        o = summary["reference"]["overall_m"]
        print(
            f"distance to the reference: median {_fmt(o['median'], 1000)} mm, "
            f"p90 {_fmt(o['p90'], 1000)} mm over {o['n']} keypoints"
        )
    print(f"{summary['scores']} -> {out}/report.md")


def _score_csv(args: argparse.Namespace) -> dict:
    seq = load_sequence(args.input)
    pred = read_tracks3d_csv(args.pred)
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
    return evaluate(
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


def _skeleton(args: argparse.Namespace) -> Skeleton:
    """``--skeleton``, else the shipped one the bag's detections name, else the pigeon."""
    from muppet3d_ros.offline.pipeline import bag_keypoint_names

    if args.skeleton:
        return load_skeleton(args.skeleton)
    if not (_is_bag(args.input) and args.source == "detections"):
        return PIGEON
    names = bag_keypoint_names(args.input)
    if names is None:
        return PIGEON
    found = shipped_skeleton_with(names)
    if found is None:
        raise SkeletonError(
            f"{args.input}: its detections name keypoints {list(names)}, which no shipped "
            f"skeleton ({shipped_skeletons()}) has; write a skeleton YAML with them (see "
            "muppet3d_ros/skeletons/mouse.yaml) and pass it with --skeleton FILE"
        )
    print(f"skeleton: {found.name} (the keypoints the bag's detections name)")
    return found


def run(args: argparse.Namespace) -> int:
    from muppet3d_ros.eval.offline import evaluate_bag, evaluate_pop3d
    from muppet3d_ros.offline.pipeline import SIMULATOR_WORLD, PipelineConfig

    mode = DEPRECATED_MODES.get(args.mode, args.mode or "")
    try:
        skeleton = _skeleton(args)
        config = PipelineConfig(
            mode=mode, num_animals=args.animals, skeleton=skeleton, every=args.every
        )
        needs_model = not (args.pred or (_is_bag(args.input) and args.source == "detections"))
        estimator = None
        if needs_model:
            from muppet3d_ros.models.factory import load_estimator

            estimator = load_estimator(
                args.model, args.weights or None, device=args.device, flip_test=args.flip_test
            )
            if mode == "paper":
                # Upstream takes the top N of the model's raw output, not a score cut.
                estimator.score_threshold = RAW_SCORE_FLOOR
        if _is_bag(args.input) and not _has_truth(args.input):
            from muppet3d_ros.eval.no_truth import describe_bag

            reference = (
                load_reference(args.reference, skeleton, args.reference_unit_scale)
                if args.reference
                else None
            )
            summary = describe_bag(args.input, args.out, args.source, config, estimator, reference)
            _print_no_truth(summary, args.out)
            return 0
        if args.reference:
            raise ValueError(
                "--reference is for bags without ground truth; this input is scored against "
                "its own ground truth"
            )
        if _is_bag(args.input):
            config.algorithm = dict(SIMULATOR_WORLD)
            metrics = evaluate_bag(
                args.input, args.out, args.source, config, estimator, args.match, args.start_frame
            )
        elif args.pred:
            metrics = _score_csv(args)
        else:
            metrics = evaluate_pop3d(
                args.input, args.out, estimator, config, args.match, args.max_frames
            )
    except (
        Pop3DError,
        CalibrationError,
        BagError,
        SkeletonError,
        ReferenceFileError,
        WeightsError,
        ValueError,
        FileNotFoundError,
    ) as exc:
        print(f"muppet3d eval: {exc}", file=sys.stderr)
        return 2
    o, t = metrics["pose3d"]["overall"], metrics["track3d"]
    window = metrics["meta"].get("scored_window")
    if window:
        print(window)
    print(
        ("PARTIAL: " if "upstream_failure" in metrics["meta"] else "")
        + f"RMSE {1000 * o['rmse']:.1f} mm, median {1000 * o['median']:.1f} mm, "
        f"PCK05 {100 * o['pck05']:.1f} %, PCK10 {100 * o['pck10']:.1f} %; "
        f"3D MOTA {t['MOTA']:.3f}, IDF1 {t['IDF1']:.3f}, IDS {t['IDS']}, HOTA {t['HOTA']:.3f} "
        f"-> {args.out}/report.md"
    )
    return 0
