"""Train the fast pose model from COCO-keypoints data (or simulator ground truth), or score one.

Examples::

    muppet3d train --from-sim data/sim --seeds 0:40          # simulator -> COCO
    muppet3d train --data data/sim --out runs/fast --epochs 30 --time-limit 25
    muppet3d train --evaluate runs/fast/best.pt --data data/sim_test
"""

from __future__ import annotations

import argparse
import json
import shutil
import sys
from pathlib import Path

import torch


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
    parser.add_argument("--data", help="COCO keypoints JSON, or a folder with one and its images")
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
    sim.add_argument("--every", type=int, default=5, help="keep every N-th frame")
    parser.add_argument("--evaluate", metavar="CKPT", help="score CKPT on --data and exit")
    parser.add_argument(
        "--init", metavar="CKPT", help="start from this fast pose checkpoint's weights"
    )
    parser.add_argument("--ship", metavar="PT", help="copy the best checkpoint here when done")


def run(args: argparse.Namespace) -> int:
    from ..models.base import WeightsError, resolve_device
    from ..models.coco import load_coco

    if args.threads:
        torch.set_num_threads(args.threads)
    if args.from_sim:
        from ..models.coco import export_sim

        n = export_sim(
            args.from_sim, args.seeds, args.animals, args.duration, args.every, log=print
        )
        print(f"wrote {n} images to {args.from_sim}")
        if not args.out:
            return 0
        args.data = args.data or args.from_sim
    if not args.data:
        print("error: --data is required (or --from-sim)", file=sys.stderr)
        return 2
    try:
        images = load_coco(args.data)
    except (OSError, ValueError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    if args.evaluate:
        from ..models.base import load_estimator
        from ..models.coco import read_image
        from ..models.evaluate import pose_accuracy

        try:
            est = load_estimator("fast", args.evaluate, device=args.device)
        except WeightsError as exc:
            print(f"error: {exc}", file=sys.stderr)
            return 2
        preds = []
        for i in range(0, len(images), 8):
            preds += est.predict([read_image(im.path) for im in images[i : i + 8]])
        gt_kp = [im.keypoints.copy() for im in images]
        for kp in gt_kp:
            kp[..., 2] = kp[..., 2] >= 2
        acc = pose_accuracy(preds, [im.boxes for im in images], gt_kp)
        print(json.dumps({k: round(v, 4) for k, v in acc.items()}))
        return 0
    if not args.out:
        print("error: --out is required for training", file=sys.stderr)
        return 2
    from ..models.fast_pose import DEFAULT_INPUT_SIZE
    from ..models.train_fast import train

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    log_file = open(out / "train.log", "a", encoding="utf-8")  # noqa: SIM115

    def log(line: str) -> None:
        print(line, flush=True)
        log_file.write(line + "\n")
        log_file.flush()

    log(f"command: muppet3d train {' '.join(sys.argv[2:])}")
    try:
        summary = train(
            images,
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
        )
    except WeightsError as exc:
        log_file.close()
        print(f"error: {exc}", file=sys.stderr)
        return 2
    log(f"done: {json.dumps(summary)}")
    log_file.close()
    if args.ship and Path(summary["best_path"]).exists():
        shutil.copyfile(summary["best_path"], args.ship)
        print(f"copied best checkpoint to {args.ship}")
    return 130 if summary["interrupted"] else 0
