"""Training FastPoseNet for any skeleton from labelled images: augmentation, validation,
best-checkpoint keeping.

Images are letterboxed once into the network input and kept in memory; each
step augments them (random scale and shift, horizontal flip with the skeleton's
left/right keypoints swapped, brightness and contrast) and encodes dense
targets. With ``crop_size`` each step sees a crop around a random animal
instead of the whole input: the network is fully convolutional, so it learns
at the input's resolution for a fraction of the cost, where animals are small
in a large frame. The checkpoint with the lowest validation loss is kept (as
the paper selects its models), and written again on every improvement, so an
interrupted run still leaves its best model behind.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import cv2
import numpy as np
import torch

from ..core.flip_test import mirror_labels
from ..core.keypoints import PIGEON, Skeleton
from .base import WeightsError
from .fast_pose import (
    DEFAULT_INPUT_SIZE,
    encode_targets,
    letterbox,
    load_fast_pose,
    normalise,
    pose_loss,
    save_fast_pose,
)
from .fast_pose_net import STRIDE, FastPoseNet

if TYPE_CHECKING:
    from .labels import LabeledImage


@dataclass
class Sample:
    """One letterboxed image with its boxes and keypoints in network-input pixels."""

    image: np.ndarray
    boxes: np.ndarray
    keypoints: np.ndarray


def prepare(images: Sequence[LabeledImage], input_size: tuple[int, int]) -> list[Sample]:
    """Read and letterbox every image; annotations scaled alike."""
    out = []
    for item in images:
        boxed, s = letterbox(item.read(), input_size)
        kp = item.keypoints.copy()
        kp[..., :2] *= s
        out.append(Sample(boxed, item.boxes * s, kp))
    return out


def augment(
    sample: Sample,
    rng: np.random.Generator,
    skeleton: Skeleton = PIGEON,
    crop_size: tuple[int, int] | None = None,
) -> Sample:
    """Random scale/shift, flip and photometric change of one sample (a new copy).

    With ``crop_size`` (w, h) the result is that big, centred near a random animal
    (anywhere in an image without one); else it is the sample's size.
    """
    h, w = sample.image.shape[:2]
    s = rng.uniform(0.7, 1.3)
    if crop_size is None:
        out_w, out_h = w, h
        cx, cy = w / 2, h / 2
        tx = cx - s * cx + rng.uniform(-0.15, 0.15) * w
        ty = cy - s * cy + rng.uniform(-0.15, 0.15) * h
    else:
        out_w, out_h = crop_size
        if len(sample.boxes):
            box = sample.boxes[rng.integers(len(sample.boxes))]
            px, py = (box[0] + box[2]) / 2, (box[1] + box[3]) / 2
        else:
            px, py = rng.uniform(0, w), rng.uniform(0, h)
        # The animal lands anywhere in the middle two thirds of the crop.
        tx = out_w / 2 - s * px + rng.uniform(-1 / 3, 1 / 3) * out_w
        ty = out_h / 2 - s * py + rng.uniform(-1 / 3, 1 / 3) * out_h
    M = np.array([[s, 0, tx], [0, s, ty]], np.float64)
    image = cv2.warpAffine(sample.image, M, (out_w, out_h), flags=cv2.INTER_LINEAR, borderValue=0)
    boxes = sample.boxes * s + np.array([tx, ty, tx, ty])
    kp = sample.keypoints.copy()
    kp[..., 0] = kp[..., 0] * s + tx
    kp[..., 1] = kp[..., 1] * s + ty
    if rng.random() < 0.5:
        image = image[:, ::-1]
        boxes, kp = mirror_labels(boxes, kp, out_w, skeleton)
    x, y = kp[..., 0], kp[..., 1]
    kp[(x < 0) | (x >= out_w) | (y < 0) | (y >= out_h), 2] = 0
    cx, cy = (boxes[:, 0] + boxes[:, 2]) / 2, (boxes[:, 1] + boxes[:, 3]) / 2
    keep = (cx >= 0) & (cx < out_w) & (cy >= 0) & (cy < out_h)
    boxes = np.clip(boxes[keep], 0, [out_w, out_h, out_w, out_h])
    gain, bias = rng.uniform(0.7, 1.3), rng.uniform(-25, 25)
    image = cv2.convertScaleAbs(np.ascontiguousarray(image), alpha=gain, beta=bias)
    return Sample(image, boxes, kp[keep])


def make_batch(
    samples: list[Sample], device: torch.device
) -> tuple[torch.Tensor, dict[str, torch.Tensor]]:
    """Network input and stacked targets for a list of samples."""
    h, w = samples[0].image.shape[:2]
    out_hw = (h // STRIDE, w // STRIDE)
    targets = [encode_targets(s.boxes, s.keypoints, out_hw) for s in samples]
    x = normalise(np.stack([s.image for s in samples]), device)
    tgt = {k: torch.from_numpy(np.stack([t[k] for t in targets])).to(device) for k in targets[0]}
    return x, tgt


def _fmt(seconds: float) -> str:
    m, s = divmod(int(max(seconds, 0)), 60)
    return f"{m}m{s:02d}s"


def train(
    images: Sequence[LabeledImage],
    out_dir: str | Path,
    epochs: int = 30,
    batch_size: int = 16,
    lr: float = 2e-3,
    width: int = 16,
    input_size: tuple[int, int] = DEFAULT_INPUT_SIZE,
    val_fraction: float = 0.1,
    time_limit_s: float | None = None,
    seed: int = 0,
    device: torch.device | None = None,
    log: Callable[[str], None] = print,
    init: str | Path | None = None,
    skeleton: Skeleton = PIGEON,
    crop_size: tuple[int, int] | None = None,
) -> dict[str, object]:
    """Train a network for ``skeleton`` (the images' keypoints are in its order), keeping
    ``out_dir/best.pt`` (lowest validation loss) and ``out_dir/last.pt``, both with the
    skeleton stored.

    The validation split is the last ``val_fraction`` of the images in their
    given order (consecutive frames are near copies, so a random split would
    leak). Ctrl-C (``KeyboardInterrupt``) ends training early; the best
    checkpoint so far stays. ``init`` starts from that checkpoint's weights instead
    of random ones (it must have this run's width and skeleton; :class:`WeightsError`
    otherwise); the optimiser and learning-rate schedule start afresh. ``crop_size``
    trains on crops of the letterboxed images (see the module docstring); validation
    stays on whole images. Returns a summary (best epoch and losses, timing).
    """
    device = device or torch.device("cpu")
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    # The initial weights are checked before the (slow) data loading.
    net = (
        _initial_weights(init, width, skeleton)
        if init
        else FastPoseNet(skeleton.num_keypoints, width)
    )
    net = net.to(device)
    if init:
        log(f"init: weights from {init}")
    n_val = max(1, round(len(images) * val_fraction)) if len(images) > 1 else 0
    train_items, val_items = images[: len(images) - n_val], images[len(images) - n_val :]
    t0 = time.monotonic()
    train_set = prepare(train_items, input_size)
    val_set = prepare(val_items, input_size)
    val_batches = [
        make_batch(val_set[i : i + batch_size], device) for i in range(0, len(val_set), batch_size)
    ]
    log(
        f"data: {len(train_set)} training, {len(val_set)} validation images "
        f"at {input_size[0]}x{input_size[1]} (loaded in {time.monotonic() - t0:.1f} s)"
    )

    opt = torch.optim.AdamW(net.parameters(), lr=lr, weight_decay=1e-4)
    steps_per_epoch = max(1, len(train_set) // batch_size)
    total_steps = epochs * steps_per_epoch
    _set_lr(opt, lr, 0, total_steps, 0.0, time_limit_s)
    meta_base = {
        "width": width,
        "input_size": list(input_size),
        "batch_size": batch_size,
        "lr": lr,
        "train_images": len(train_set),
        "val_images": len(val_set),
        "init": str(init) if init else None,
        "crop_size": list(crop_size) if crop_size else None,
    }
    best = {"val_loss": math.inf, "epoch": -1}
    start = time.monotonic()
    step = 0
    interrupted = False
    try:
        for epoch in range(1, epochs + 1):
            net.train()
            order = rng.permutation(len(train_set))
            running = []
            for b in range(steps_per_epoch):
                idx = order[b * batch_size : (b + 1) * batch_size]
                batch = [augment(train_set[i], rng, skeleton, crop_size) for i in idx]
                x, tgt = make_batch(batch, device)
                terms = pose_loss(net(x), tgt)
                opt.zero_grad(set_to_none=True)
                terms["total"].backward()
                torch.nn.utils.clip_grad_norm_(net.parameters(), 10.0)
                opt.step()
                step += 1
                _set_lr(opt, lr, step, total_steps, time.monotonic() - start, time_limit_s)
                running.append(float(terms["total"].detach()))
                elapsed = time.monotonic() - start
                if step % 20 == 0 or b == steps_per_epoch - 1:
                    rate = step * batch_size / elapsed
                    left = (total_steps - step) * elapsed / step
                    if time_limit_s is not None:
                        left = min(left, time_limit_s - elapsed)
                    log(
                        f"epoch {epoch}/{epochs} step {b + 1}/{steps_per_epoch} "
                        f"loss {np.mean(running[-20:]):.3f} {rate:.1f} img/s "
                        f"elapsed {_fmt(elapsed)} left {_fmt(left)}"
                    )
                if time_limit_s is not None and elapsed > time_limit_s:
                    break
            val_loss = _validate(net, val_batches) if val_batches else float(np.mean(running))
            improved = val_loss < best["val_loss"]
            meta = {
                **meta_base,
                "epoch": epoch,
                "val_loss": val_loss,
                "train_loss": float(np.mean(running)),
            }
            if improved:
                best = {"val_loss": val_loss, "epoch": epoch}
                save_fast_pose(out_dir / "best.pt", net, input_size, meta, skeleton)
            save_fast_pose(out_dir / "last.pt", net, input_size, meta, skeleton)
            log(
                f"epoch {epoch}: train loss {np.mean(running):.4f} val loss {val_loss:.4f}"
                + (" (best, saved)" if improved else "")
            )
            if time_limit_s is not None and time.monotonic() - start > time_limit_s:
                log(f"time limit {_fmt(time_limit_s)} reached; stopping")
                break
    except KeyboardInterrupt:
        interrupted = True
        log(f"interrupted; best checkpoint (epoch {best['epoch']}) kept in {out_dir / 'best.pt'}")
    return {
        **best,
        "steps": step,
        "seconds": time.monotonic() - start,
        "interrupted": interrupted,
        "best_path": str(out_dir / "best.pt"),
    }


def _initial_weights(path: str | Path, width: int, skeleton: Skeleton) -> FastPoseNet:
    """The network of checkpoint ``path``, checked to be the architecture and keypoint
    layout this run trains."""
    net, ckpt = load_fast_pose(path)
    if net.width != width:
        raise WeightsError(
            f"initial weights {str(path)!r} are FastPoseNet width {net.width}, but this run "
            f"trains width {width}; pass --width {net.width} or leave out --init"
        )
    if tuple(ckpt["keypoint_names"]) != skeleton.keypoints:
        raise WeightsError(
            f"initial weights {str(path)!r} predict keypoints {ckpt['keypoint_names']}, but "
            f"this run trains skeleton {skeleton.name!r} {list(skeleton.keypoints)}; start "
            "from a checkpoint of the same skeleton or leave out --init"
        )
    return net


def _set_lr(
    opt: torch.optim.Optimizer,
    peak: float,
    step: int,
    total_steps: int,
    elapsed_s: float,
    time_limit_s: float | None,
) -> None:
    """Linear warm-up, then cosine decay over the run's progress: steps done, or time
    spent where a time limit ends the run sooner, so the rate anneals either way."""
    progress = step / total_steps
    if time_limit_s:
        progress = max(progress, elapsed_s / time_limit_s)
    warm = min(1.0, progress / 0.05)
    lr = peak * warm * 0.5 * (1 + math.cos(math.pi * min(progress, 1.0)))
    for group in opt.param_groups:
        group["lr"] = max(lr, peak * 1e-3)


def _validate(net: FastPoseNet, batches: list) -> float:
    net.eval()
    with torch.inference_mode():
        losses = [float(pose_loss(net(x), tgt)["total"]) * len(x) for x, tgt in batches]
    n = sum(len(x) for x, _ in batches)
    return sum(losses) / n
