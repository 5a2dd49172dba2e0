"""The fast default pose model: targets, loss, decoding and the estimator around FastPoseNet.

Coordinates: pixels with the origin at the top-left corner of the top-left
pixel (as OpenCV and :mod:`muppet3d_ros.core.camera`). An image is letterboxed
into the network input (scaled by ``s``, padded right/bottom); output cell
``(i, j)`` covers input pixels ``[4j, 4j+4) x [4i, 4i+4)``, so a position in
cells is ``s * pixel / 4``, in both encoding and decoding.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np
import torch
import torch.nn.functional as F

from ..core.keypoints import PIGEON, Skeleton, SkeletonError, skeleton_from_dict
from .base import PoseEstimator, WeightsError, as_skeleton, load_checkpoint, resolve_device
from .fast_pose_net import STRIDE, FastPoseNet, for_inference

CHECKPOINT_FORMAT = "muppet3d_fast_pose"
# Version 2 stores the skeleton; version 1 checkpoints are the pigeon's.
CHECKPOINT_VERSION = 2
DEFAULT_INPUT_SIZE = (512, 288)  # (width, height): 640x360 scaled by 0.8
PIXEL_MEAN = 0.45
PIXEL_STD = 0.25
KP_SIGMA = 1.0  # keypoint-heatmap Gaussian sigma, in output cells


def letterbox(image: np.ndarray, input_size: tuple[int, int]) -> tuple[np.ndarray, float]:
    """Scale ``image`` to fit ``input_size`` (w, h) keeping its aspect, pad right/bottom with 0."""
    out, s, _ = fit_into(image, input_size)
    return out, s


def fit_into(
    image: np.ndarray, input_size: tuple[int, int], pad_value: int = 0, centre: bool = False
) -> tuple[np.ndarray, float, tuple[int, int]]:
    """:func:`letterbox` with a pad value, optionally centred (as Ultralytics' letterbox);
    returns ``(input, scale, (dx, dy))``: input pixel = image pixel * scale + (dx, dy)."""
    w_in, h_in = input_size
    h, w = image.shape[:2]
    s = min(w_in / w, h_in / h)
    nw, nh = min(w_in, round(w * s)), min(h_in, round(h * s))
    dx, dy = ((w_in - nw) // 2, (h_in - nh) // 2) if centre else (0, 0)
    out = np.full((h_in, w_in, 3), pad_value, np.uint8)
    interp = cv2.INTER_AREA if s < 1 else cv2.INTER_LINEAR
    out[dy : dy + nh, dx : dx + nw] = cv2.resize(image, (nw, nh), interpolation=interp)
    return out, s, (dx, dy)


def normalise(batch_bgr: np.ndarray, device: torch.device) -> torch.Tensor:
    """``(B, H, W, 3)`` BGR uint8 -> ``(B, 3, H, W)`` normalised RGB float tensor."""
    t = torch.from_numpy(np.ascontiguousarray(batch_bgr[..., ::-1])).to(device)
    return t.permute(0, 3, 1, 2).float().div_(255.0).sub_(PIXEL_MEAN).div_(PIXEL_STD)


# --------------------------------------------------------------------------- targets


def encode_targets(
    boxes: np.ndarray, keypoints: np.ndarray, out_hw: tuple[int, int]
) -> dict[str, np.ndarray]:
    """Dense training targets on an ``out_hw`` grid from boxes and keypoints in input pixels.

    Args:
        boxes: ``(N, 4)`` x1, y1, x2, y2 in network-input pixels.
        keypoints: ``(N, K, 3)`` x, y, v with v = 0 unlabelled, 1 occluded, 2 visible
            (COCO); occluded keypoints train the regression, only visible ones the heatmap.
        out_hw: output grid (rows, cols).

    Returns float32 maps ``center (1,H,W)``, ``reg (4+2K,H,W)`` (centre offset, log
    size, keypoint offsets), ``reg_mask (4+2K,H,W)``, ``kp_heat (K,H,W)``,
    ``kp_sub (2K,H,W)``, ``kp_sub_mask (2K,H,W)``.
    """
    H, W = out_hw
    K = keypoints.shape[1]
    center = np.zeros((1, H, W), np.float32)
    reg = np.zeros((4 + 2 * K, H, W), np.float32)
    reg_mask = np.zeros_like(reg)
    kp_heat = np.zeros((K, H, W), np.float32)
    kp_sub = np.zeros((2 * K, H, W), np.float32)
    kp_sub_mask = np.zeros((2 * K, H, W), np.float32)
    out = {
        "center": center,
        "reg": reg,
        "reg_mask": reg_mask,
        "kp_heat": kp_heat,
        "kp_sub": kp_sub,
        "kp_sub_mask": kp_sub_mask,
    }
    if len(boxes) == 0:
        return out
    b = np.asarray(boxes, np.float64) / STRIDE
    kp = np.asarray(keypoints, np.float64).copy()
    kp[..., :2] /= STRIDE
    c = np.stack([(b[:, 0] + b[:, 2]) / 2, (b[:, 1] + b[:, 3]) / 2], 1)
    wh = np.maximum(b[:, 2:] - b[:, :2], 1e-3)
    ci = np.floor(c).astype(int)
    inside = (ci[:, 0] >= 0) & (ci[:, 0] < W) & (ci[:, 1] >= 0) & (ci[:, 1] < H)
    b, kp, c, wh, ci = b[inside], kp[inside], c[inside], wh[inside], ci[inside]
    if len(b) == 0:
        return out
    ys, xs = np.mgrid[0:H, 0:W]
    # Centre heatmap: a Gaussian per animal, sigma a sixth of its smaller side.
    sig = np.maximum(wh.min(1) / 6.0, 0.8)
    g = np.exp(
        -((xs[None] - ci[:, 0, None, None]) ** 2 + (ys[None] - ci[:, 1, None, None]) ** 2)
        / (2 * sig[:, None, None] ** 2)
    )
    center[0] = g.max(0)
    # Regression targets at the centre cell; smaller animals win shared cells (drawn last).
    order = np.argsort(-wh.prod(1))
    for n in order:
        x, y = ci[n]
        reg[0:2, y, x] = c[n] - ci[n]
        reg[2:4, y, x] = np.log(wh[n])
        reg_mask[0:4, y, x] = 1
        lab = kp[n, :, 2] > 0
        rel = kp[n, :, :2] - ci[n]
        reg[4::2, y, x] = np.where(lab, rel[:, 0], 0)
        reg[5::2, y, x] = np.where(lab, rel[:, 1], 0)
        reg_mask[4::2, y, x] = lab
        reg_mask[5::2, y, x] = lab
    # Keypoint heatmaps from visible keypoints, sub-cell offsets at their cells.
    vis = (kp[..., 2] >= 2) & np.isfinite(kp[..., 0]) & np.isfinite(kp[..., 1])
    n_idx, k_idx = np.nonzero(vis)
    p = kp[n_idx, k_idx, :2]
    pi = np.floor(p).astype(int)
    ok = (pi[:, 0] >= 0) & (pi[:, 0] < W) & (pi[:, 1] >= 0) & (pi[:, 1] < H)
    p, pi, k_idx = p[ok], pi[ok], k_idx[ok]
    if len(p):
        d2 = (xs[None] - pi[:, 0, None, None]) ** 2 + (ys[None] - pi[:, 1, None, None]) ** 2
        gk = np.exp(-d2 / (2 * KP_SIGMA**2))
        for k in range(K):
            sel = k_idx == k
            if sel.any():
                kp_heat[k] = gk[sel].max(0)
        kp_sub[2 * k_idx, pi[:, 1], pi[:, 0]] = p[:, 0] - pi[:, 0]
        kp_sub[2 * k_idx + 1, pi[:, 1], pi[:, 0]] = p[:, 1] - pi[:, 1]
        kp_sub_mask[2 * k_idx, pi[:, 1], pi[:, 0]] = 1
        kp_sub_mask[2 * k_idx + 1, pi[:, 1], pi[:, 0]] = 1
    return out


# --------------------------------------------------------------------------- loss


def _focal(logits: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """CenterNet's penalty-reduced focal loss (alpha 2, beta 4), summed."""
    p = torch.sigmoid(logits).clamp(1e-4, 1 - 1e-4)
    pos = target.ge(0.999).float()
    pos_loss = -torch.log(p) * (1 - p) ** 2 * pos
    neg_loss = -torch.log(1 - p) * p**2 * (1 - target) ** 4 * (1 - pos)
    return (pos_loss.sum() + neg_loss.sum()) / pos.sum().clamp(min=1.0)


Maps = dict[str, torch.Tensor]


def pose_loss(out: Maps, tgt: Maps) -> Maps:
    """Loss terms and their weighted ``total`` for a batch of network outputs and targets."""
    reg_pred = torch.cat([out["center_offset"], out["size"], out["kp_offset"]], 1)
    m = tgt["reg_mask"]
    n_obj = m[:, 0].sum().clamp(min=1.0)
    l1 = (reg_pred - tgt["reg"]).abs() * m
    sm = tgt["kp_sub_mask"]
    terms = {
        "center": _focal(out["center"], tgt["center"]),
        "offset": l1[:, 0:2].sum() / n_obj,
        "size": l1[:, 2:4].sum() / n_obj,
        "kp_offset": l1[:, 4:].sum() / m[:, 4:].sum().clamp(min=1.0),
        "kp_heat": _focal(out["kp_heat"], tgt["kp_heat"]),
        "kp_sub": ((out["kp_sub"] - tgt["kp_sub"]).abs() * sm).sum() / sm.sum().clamp(min=1.0),
    }
    terms["total"] = (
        terms["center"]
        + terms["offset"]
        + 0.5 * terms["size"]
        + terms["kp_offset"]
        + terms["kp_heat"]
        + terms["kp_sub"]
    )
    return terms


# --------------------------------------------------------------------------- decoding


def _peaks(heat: torch.Tensor, k: int) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Top-``k`` 3x3 local maxima of ``(B, C, H, W)`` probabilities: scores, xs, ys (B, C, k)."""
    B, C, H, W = heat.shape
    keep = heat == F.max_pool2d(heat, 3, 1, 1)
    scores, idx = (heat * keep).view(B, C, -1).topk(min(k, H * W), dim=-1)
    return scores, idx % W, idx // W


def _gather(maps: torch.Tensor, xs: torch.Tensor, ys: torch.Tensor) -> torch.Tensor:
    """``maps (B, C, H, W)`` at integer cells ``xs, ys (B, N)`` -> ``(B, N, C)``."""
    B, C, _, W = maps.shape
    idx = (ys * W + xs).unsqueeze(1).expand(B, C, -1)
    return maps.reshape(B, C, -1).gather(2, idx).permute(0, 2, 1)


def decode(
    out: dict[str, torch.Tensor], max_animals: int, snap_threshold: float = 0.3
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Network outputs -> ``scores (B, N)``, ``boxes (B, N, 4)``, ``keypoints (B, N, K, 3)``.

    Positions are in output cells; ``N = max_animals`` candidates per image,
    sorted by score (the caller applies the score threshold).
    """
    center = torch.sigmoid(out["center"])
    B, _, H, W = center.shape
    K = out["kp_heat"].shape[1]
    scores, xs, ys = _peaks(center, max_animals)
    scores, xs, ys = scores[:, 0], xs[:, 0], ys[:, 0]  # (B, N)
    base = torch.stack([xs, ys], -1).float()  # (B, N, 2)
    c = base + _gather(out["center_offset"], xs, ys)
    wh = _gather(out["size"], xs, ys).clamp(max=8.0).exp()
    boxes = torch.cat([c - wh / 2, c + wh / 2], -1)
    reg_kp = base.unsqueeze(2) + _gather(out["kp_offset"], xs, ys).view(B, -1, K, 2)  # (B,N,K,2)

    # Keypoint-heatmap peaks, refined by the sub-cell offsets at their cells.
    kp_heat = torch.sigmoid(out["kp_heat"])
    P = 2 * max_animals
    ps, px, py = _peaks(kp_heat, P)  # (B, K, P)
    sub = _gather(out["kp_sub"], px.view(B, -1), py.view(B, -1)).view(B, K, -1, K, 2)
    sub = sub[:, torch.arange(K), :, torch.arange(K)].permute(1, 0, 2, 3)  # own channels
    peak_xy = torch.stack([px, py], -1).float() + sub  # (B, K, P, 2)
    # Nearest peak to each regressed keypoint, if inside the animal's box (grown by a
    # quarter of its size) and within half its larger side.
    d = (reg_kp.unsqueeze(3) - peak_xy.unsqueeze(1)).norm(dim=-1)  # (B, N, K, P)
    margin = (wh / 4).view(B, -1, 1, 1, 2)
    lo = (boxes[..., :2]).view(B, -1, 1, 1, 2) - margin
    hi = (boxes[..., 2:]).view(B, -1, 1, 1, 2) + margin
    pxy = peak_xy.unsqueeze(1)
    ok = ((pxy >= lo) & (pxy <= hi)).all(-1) & (ps.unsqueeze(1) > snap_threshold)
    ok &= d <= (wh.max(-1).values / 2).view(B, -1, 1, 1)
    d = torch.where(ok, d, torch.full_like(d, float("inf")))
    best_d, best = d.min(-1)  # (B, N, K)
    snapped = torch.isfinite(best_d)
    best_xy = peak_xy.unsqueeze(1).expand(-1, reg_kp.shape[1], -1, -1, -1)
    best_xy = best_xy.gather(3, best[..., None, None].expand(-1, -1, -1, 1, 2)).squeeze(3)
    best_s = ps.unsqueeze(1).expand(-1, reg_kp.shape[1], -1, -1).gather(3, best[..., None])
    kxy = torch.where(snapped[..., None], best_xy, reg_kp)
    # Confidence: the heatmap peak where snapped, else the heatmap at the regressed cell.
    rx = reg_kp[..., 0].round().long().clamp(0, W - 1)
    ry = reg_kp[..., 1].round().long().clamp(0, H - 1)
    flat = kp_heat.view(B, K, -1)
    at_reg = flat.gather(2, (ry * W + rx).permute(0, 2, 1)).permute(0, 2, 1)  # (B, N, K)
    conf = torch.where(snapped, best_s.squeeze(-1), at_reg)
    return scores, boxes, torch.cat([kxy, conf.unsqueeze(-1)], -1)


# --------------------------------------------------------------------------- checkpoint


def save_fast_pose(
    path: str | Path,
    net: FastPoseNet,
    input_size: tuple[int, int],
    meta: dict | None = None,
    skeleton: Skeleton = PIGEON,
) -> None:
    """Save ``net`` (float16 weights, to keep shipped files small) with its configuration
    and ``skeleton`` (its file form and keypoint names: the network's output order)."""
    if net.num_keypoints != skeleton.num_keypoints:
        raise SkeletonError(
            f"FastPoseNet has {net.num_keypoints} keypoints but skeleton {skeleton.name!r} "
            f"has {skeleton.num_keypoints}; save it with the skeleton it was built for"
        )
    state = {k: (v.half() if v.is_floating_point() else v) for k, v in net.state_dict().items()}
    torch.save(
        {
            "format": CHECKPOINT_FORMAT,
            "version": CHECKPOINT_VERSION,
            "width": net.width,
            "num_keypoints": net.num_keypoints,
            "input_size": list(input_size),
            "keypoint_names": list(skeleton.keypoints),
            "skeleton": skeleton.to_dict(),
            "state_dict": state,
            "meta": meta or {},
        },
        Path(path),
    )


def checkpoint_skeleton(ckpt: dict, path: str | Path) -> Skeleton:
    """The skeleton a fast pose checkpoint was trained for (version 1: the pigeon)."""
    if "skeleton" not in ckpt:
        return PIGEON
    try:
        skeleton = skeleton_from_dict(ckpt["skeleton"], f"{path} (stored skeleton)")
    except (SkeletonError, KeyError, TypeError) as exc:
        raise WeightsError(
            f"weights file {str(path)!r}: its stored skeleton is broken ({exc}); re-train or "
            "re-save it with save_fast_pose"
        ) from exc
    if list(skeleton.keypoints) != list(ckpt["keypoint_names"]):
        raise WeightsError(
            f"weights file {str(path)!r}: stored skeleton {list(skeleton.keypoints)} and "
            f"keypoint names {ckpt['keypoint_names']} differ; re-save it with save_fast_pose"
        )
    return skeleton


def load_fast_pose(path: str | Path) -> tuple[FastPoseNet, dict]:
    """Load a checkpoint written by :func:`save_fast_pose`; returns ``(net, checkpoint)``.

    ``checkpoint["skeleton"]`` is the :class:`Skeleton` it was trained for (the
    pigeon for version 1 checkpoints, which store only the keypoint names).
    """
    ckpt = load_checkpoint(path)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        raise WeightsError(
            f"weights file {str(path)!r} is not a fast pose checkpoint (format "
            f"{CHECKPOINT_FORMAT!r}); train one with `muppet3d train`, or use model "
            "'keypoint_rcnn' for KeypointRCNN checkpoints"
        )
    ckpt = {**ckpt, "skeleton": checkpoint_skeleton(ckpt, path)}
    if int(ckpt["num_keypoints"]) != len(ckpt["keypoint_names"]):
        raise WeightsError(
            f"weights file {str(path)!r}: {ckpt['num_keypoints']} keypoints but "
            f"{len(ckpt['keypoint_names'])} keypoint names; re-save it with save_fast_pose"
        )
    net = FastPoseNet(int(ckpt["num_keypoints"]), int(ckpt["width"]))
    state = {k: v.float() if v.is_floating_point() else v for k, v in ckpt["state_dict"].items()}
    try:
        net.load_state_dict(state, strict=True)
    except RuntimeError as exc:
        raise WeightsError(f"weights file {str(path)!r} does not fit FastPoseNet: {exc}") from exc
    return net.eval(), ckpt


# --------------------------------------------------------------------------- estimator


class FastPoseEstimator(PoseEstimator):
    """:class:`FastPoseNet` behind the :class:`PoseEstimator` interface; batches all images.

    Detections come in the checkpoint's skeleton, or in ``skeleton`` (a
    :class:`Skeleton`, a shipped skeleton's name or a skeleton file) where one
    is given: it must name the checkpoint's keypoints, in any order.
    """

    def __init__(
        self,
        weights: str | Path,
        device: str = "auto",
        score_threshold: float = 0.3,
        max_animals: int = 10,
        flip_test: bool = False,
        skeleton: Skeleton | str | Path | None = None,
    ) -> None:
        super().__init__(score_threshold, max_animals, flip_test)
        self.device = resolve_device(device)
        net, ckpt = load_fast_pose(weights)
        self.keypoint_names = tuple(ckpt["keypoint_names"])
        self.skeleton = as_skeleton(skeleton, ckpt["skeleton"])
        self.check_keypoint_order(f"weights file {str(weights)!r}")
        self.net = for_inference(net).to(self.device)
        self.input_size = tuple(int(v) for v in ckpt["input_size"])
        self.meta = ckpt.get("meta", {})

    def _predict_raw(
        self, images: Sequence[np.ndarray]
    ) -> list[tuple[np.ndarray, np.ndarray, np.ndarray]]:
        boxed = [letterbox(im, self.input_size) for im in images]
        scores, boxes, kps = decode(self._maps(np.stack([b for b, _ in boxed])), self.max_animals)
        scores, boxes, kps = scores.cpu().numpy(), boxes.cpu().numpy(), kps.cpu().numpy()
        result = []
        for i, (_, s) in enumerate(boxed):
            keep = scores[i] >= self.score_threshold
            k = kps[i][keep].astype(np.float64)
            k[..., :2] *= STRIDE / s
            result.append((boxes[i][keep].astype(np.float64) * STRIDE / s, scores[i][keep], k))
        return result

    def _maps(self, batch_bgr: np.ndarray) -> dict[str, torch.Tensor]:
        """The network's maps for a ``(B, H, W, 3)`` letterboxed BGR batch."""
        return self.net(normalise(batch_bgr, self.device))
