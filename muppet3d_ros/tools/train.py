"""Train the fast pose model from SLEAP or COCO-keypoints labels, simulator or 3D-POP ground
truth; or score a pose model's 2D accuracy on such data.

Examples::

    muppet3d train --from-sim data/sim --seeds 0:40          # simulator -> COCO
    muppet3d train --data data/sim --out runs/fast --epochs 30 --time-limit 25
    muppet3d train --evaluate runs/fast/best.pt --data data/sim_test
    muppet3d train --data SEQ/TrainingSplit/Train --out runs/pop3d        # 3D-POP split
    muppet3d train --evaluate KPRCNN_3DPOP_Best.pt --model keypoint_rcnn \
        --data SEQ/TrainingSplit/Test                          # the paper's model, its split
    muppet3d train --data clip.slp --skeleton fly13 --test-fraction 0.2 \
        --input-size 512x512 --crop 256x256 --out runs/flies   # SLEAP labels, held-out test

The keypoint layout is ``--skeleton`` (a shipped name or a skeleton YAML), else the
labels' own: the shipped skeleton of that name where the keypoints agree (the
simulator's and 3D-POP's ``pigeon``), else the .slp's nodes, edges and symmetries
or the COCO category's keypoints and edges. ``--test-fraction`` holds the last part
of the labelled images out of training and scores the best checkpoint on it.

A 3D-POP split (or sequence) folder is read with its videos; for training its frames
are written as JPEGs with a COCO file into ``--out``/``data_<trial>_<split>``, for
``--evaluate`` they are scored straight from the videos, every camera.
"""

from __future__ import annotations

import argparse
import itertools
import json
import shutil
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np
import torch

if TYPE_CHECKING:
    from collections.abc import Iterable

    from ..eval.pop3d import Pop3DSequence
    from ..models.base import PoseEstimator


def _range(text: str) -> range:
    lo, _, hi = text.partition(":")
    return range(int(lo), int(hi)) if hi else range(int(lo), int(lo) + 1)


def _size(text: str) -> tuple[int, int]:
    w, _, h = text.lower().partition("x")
    size = (int(w), int(h))
    if size[0] % 32 or size[1] % 32:
        raise argparse.ArgumentTypeError(
            f"input size {text} must be multiples of 32 (e.g. 384x224)"
        )
    return size


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--data",
        help="SLEAP labels (.slp, with the video it names), COCO keypoints JSON, a folder "
        "with one and its images, or a 3D-POP TrainingSplit/{Train,Val,Test} (or sequence) "
        "folder",
    )
    parser.add_argument(
        "--skeleton",
        help="skeleton name (pigeon, mouse, fly, fly13, human) or YAML file; default: the "
        "labels' own",
    )
    parser.add_argument(
        "--test-fraction",
        type=float,
        default=0.0,
        help="hold out the last FRACTION of the labelled images: not trained on, scored "
        "after training (with --evaluate: score only them)",
    )
    parser.add_argument(
        "--crop",
        type=_size,
        default=None,
        help="train on WxH crops around the animals of the letterboxed input (small "
        "animals in large frames)",
    )
    parser.add_argument("--out", help="output folder for best.pt, last.pt and train.log")
    parser.add_argument("--epochs", type=int, default=30)
    parser.add_argument("--batch-size", type=int, default=16)
    parser.add_argument("--lr", type=float, default=2e-3, help="peak learning rate (one-cycle)")
    parser.add_argument("--width", type=int, default=16, help="network width (channels)")
    parser.add_argument("--input-size", type=_size, default=None, help="network input WxH")
    parser.add_argument("--val-fraction", type=float, default=0.1)
    parser.add_argument("--time-limit", type=float, default=None, help="stop after MIN minutes")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--threads", type=int, default=None, help="torch CPU threads")
    parser.add_argument("--device", default="auto", help="auto | cpu | cuda")
    sim = parser.add_argument_group("simulator ground truth -> COCO")
    sim.add_argument("--from-sim", metavar="DIR", help="write rendered simulator frames here")
    sim.add_argument("--seeds", type=_range, default=range(0, 20), help="scenario seeds A:B")
    sim.add_argument("--animals", type=_range, default=range(1, 11), help="birds per scene A:B")
    sim.add_argument("--duration", type=float, default=2.0, help="seconds per scene")
    parser.add_argument(
        "--every",
        type=int,
        default=None,
        help="keep every N-th frame (simulator: default 5; 3D-POP: default 1)",
    )
    parser.add_argument("--evaluate", metavar="CKPT", help="score CKPT on --data and exit")
    parser.add_argument(
        "--model",
        choices=("fast", "keypoint_rcnn"),
        default="fast",
        help="--evaluate: the checkpoint's model; keypoint_rcnn keeps upstream's top-N "
        "selection (N: the 3D-POP sequence's birds, else 10)",
    )
    parser.add_argument(
        "--flip-test",
        action="store_true",
        help="scoring (--evaluate, --test-fraction): average each image with its mirror",
    )
    parser.add_argument(
        "--init", metavar="CKPT", help="start from this fast pose checkpoint's weights"
    )
    parser.add_argument("--ship", metavar="PT", help="copy the best checkpoint here when done")


def _pop3d(data: str) -> Pop3DSequence | None:
    """The 3D-POP sequence or split at ``data``, or None for COCO data."""
    from ..eval.pop3d import is_pop3d, load_sequence

    return load_sequence(data) if is_pop3d(data) else None


def _export_pop3d(seq: Pop3DSequence, out: Path, every: int) -> Path:
    """Write ``seq``'s frames and a COCO file under ``out``; returns that folder."""
    from ..models.coco import export_pop3d, write_coco

    folder = out / f"data_{seq.trial}_{seq.split or 'all'}"
    records = export_pop3d(seq, folder, every)
    write_coco(records, folder / "annotations.json")
    print(f"wrote {len(records)} 3D-POP images to {folder}")
    return folder


def _visible(keypoints: np.ndarray) -> np.ndarray:
    """COCO keypoints with 1 where visible (v = 2) and 0 elsewhere: occluded ones are not scored."""
    out = keypoints.copy()
    out[..., 2] = out[..., 2] >= 2
    return out


def _score(
    est: PoseEstimator, samples: Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]]
) -> dict[str, float]:
    """:func:`~muppet3d_ros.models.evaluate.pose_accuracy` of ``est`` on ``(image, boxes,
    keypoints)`` samples, read as they are scored (a 3D-POP split holds thousands of 4K
    frames), with the number of images and figures rounded for printing."""
    from ..models.evaluate import pose_accuracy

    samples = iter(samples)
    preds, gt_boxes, gt_keypoints = [], [], []
    while batch := list(itertools.islice(samples, 8)):
        preds += est.predict([image for image, _, _ in batch])
        gt_boxes += [boxes for _, boxes, _ in batch]
        gt_keypoints += [kp for _, _, kp in batch]
    acc = pose_accuracy(preds, gt_boxes, gt_keypoints)
    return {"images": len(preds), **{k: round(v, 4) for k, v in acc.items()}}


def _labelled_samples(images: Iterable) -> Iterable[tuple[np.ndarray, np.ndarray, np.ndarray]]:
    return ((im.read(), im.boxes, _visible(im.keypoints)) for im in images)


def _evaluate(args: argparse.Namespace, seq: Pop3DSequence | None) -> int:
    """Score checkpoint ``args.evaluate`` on ``args.data``; prints the metrics as JSON."""
    from ..models.factory import load_estimator
    from ..models.labels import load_labels, scored_part

    params: dict[str, object] = {"device": args.device, "flip_test": args.flip_test}
    if args.skeleton:
        params["skeleton"] = args.skeleton
    if args.model == "keypoint_rcnn":
        birds = seq.num_individuals if seq is not None else 10
        params.update(preset="upstream", max_animals=birds)
    est = load_estimator(args.model, args.evaluate, **params)
    if seq is not None:
        samples = ((image, b, k) for _, _, image, b, k in seq.iter_annotated(args.every or 1))
    else:
        images, _ = load_labels(args.data, est.skeleton)
        samples = _labelled_samples(scored_part(images, args.test_fraction))
    print(json.dumps(_score(est, samples)))
    return 0


def run(args: argparse.Namespace) -> int:
    from ..models.base import WeightsError, as_skeleton, resolve_device
    from ..models.labels import load_labels, split_held_out

    if args.threads:
        torch.set_num_threads(args.threads)
    if args.from_sim:
        from ..models.coco import export_sim

        n = export_sim(
            args.from_sim, args.seeds, args.animals, args.duration, args.every or 5, log=print
        )
        print(f"wrote {n} images to {args.from_sim}")
        if not args.out:
            return 0
        args.data = args.data or args.from_sim
    if not args.data:
        print("error: --data is required (or --from-sim)", file=sys.stderr)
        return 2
    try:
        seq = _pop3d(args.data)
        if args.evaluate:
            return _evaluate(args, seq)
        if not args.out:
            print("error: --out is required for training", file=sys.stderr)
            return 2
        out = Path(args.out)
        if seq is not None:
            args.data = _export_pop3d(seq, out, args.every or 1)
        skeleton = as_skeleton(args.skeleton) if args.skeleton else None
        images, skeleton = load_labels(args.data, skeleton)
        train_images, test_images = split_held_out(images, args.test_fraction)
    except (OSError, ValueError, WeightsError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    from ..models.fast_pose import DEFAULT_INPUT_SIZE
    from ..models.train_fast import train

    out.mkdir(parents=True, exist_ok=True)
    log_file = open(out / "train.log", "a", encoding="utf-8")  # noqa: SIM115

    def log(line: str) -> None:
        print(line, flush=True)
        log_file.write(line + "\n")
        log_file.flush()

    log(f"command: muppet3d train {' '.join(sys.argv[2:])}")
    log(
        f"skeleton {skeleton.name!r}: {skeleton.num_keypoints} keypoints, "
        f"{len(skeleton.flip_pairs)} left/right pairs; {len(train_images)} images to train "
        f"on, the last {len(test_images)} held out for testing"
    )
    try:
        summary = train(
            train_images,
            out,
            epochs=args.epochs,
            batch_size=args.batch_size,
            lr=args.lr,
            width=args.width,
            input_size=args.input_size or DEFAULT_INPUT_SIZE,
            val_fraction=args.val_fraction,
            time_limit_s=args.time_limit * 60 if args.time_limit else None,
            seed=args.seed,
            device=resolve_device(args.device),
            log=log,
            init=args.init,
            skeleton=skeleton,
            crop_size=args.crop,
        )
    except WeightsError as exc:
        log_file.close()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    log(f"done: {json.dumps(summary)}")
    if test_images and Path(summary["best_path"]).exists():
        from ..models.factory import load_estimator

        est = load_estimator(
            "fast", summary["best_path"], device=args.device, flip_test=args.flip_test
        )
        scores = _score(est, _labelled_samples(test_images))
        (out / "test.json").write_text(json.dumps(scores, indent=1), encoding="utf-8")
        log(f"held-out test: {json.dumps(scores)}")
    log_file.close()
    if args.ship and Path(summary["best_path"]).exists():
        shutil.copyfile(summary["best_path"], args.ship)
        print(f"copied best checkpoint to {args.ship}")
    return 130 if summary["interrupted"] else 0
