"""Top-down pose: a YOLO-layout box detector, then a crop pose model on every box.

The crop model is any heatmap or SimCC export (DeepLabCut 3.x, RTMPose,
ViTPose): each box, grown by ``box_padding`` and widened or heightened to the
crop input's aspect, is cut out by one affine warp; the crops of every
animal in every image of the batch go through the crop model in one run.

Heatmaps ``(N, K, h, w)``: the peak cell, refined a quarter cell towards the
higher neighbour (the usual sub-cell step), plus the card's ``heatmap_offset``
(cells; 0 where cell j's value is the keypoint at j times the stride, as
MMPose encodes), times the stride ``input / heatmap``; confidence the peak.
SimCC ``(N, K, W*r)``, ``(N, K, H*r)``: the maximum bin / r per axis;
confidence the smaller of the two maxima (as MMPose).
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..core.keypoints import Skeleton
from .base import PoseEstimator, WeightsError
from .model_card import Stage
from .onnx_backend import DEFAULT_THREADS, make_session, run_session
from .yolo_layout import Raw, adopt_card, decode_yolo, letterboxed, to_image


def crop_windows(boxes: np.ndarray, crop_size: tuple[int, int], padding: float) -> np.ndarray:
    """Per box ``(x0, y0, scale)``: crop pixel = (image pixel - (x0, y0)) * scale."""
    w_in, h_in = crop_size
    c = (boxes[:, :2] + boxes[:, 2:]) / 2
    wh = (boxes[:, 2:] - boxes[:, :2]).clip(min=1.0) * padding
    w = np.maximum(wh[:, 0], wh[:, 1] * w_in / h_in)
    return np.column_stack([c[:, 0] - w / 2, c[:, 1] - w * h_in / w_in / 2, w_in / w])


def cut(image: np.ndarray, window: np.ndarray, stage: Stage) -> np.ndarray:
    x0, y0, s = window
    m = np.array([[s, 0, -x0 * s], [0, s, -y0 * s]])
    return cv2.warpAffine(
        image, m, stage.input_size, flags=cv2.INTER_LINEAR, borderValue=(stage.pad_value,) * 3
    )


def decode_heatmaps(heat: np.ndarray, input_size: tuple[int, int], offset: float) -> np.ndarray:
    """``(N, K, h, w)`` -> ``(N, K, 3)`` x, y in crop input pixels, peak value."""
    n, k, h, w = heat.shape
    flat = heat.reshape(n, k, -1)
    idx = flat.argmax(-1)
    ys, xs = np.divmod(idx, w)
    peak = np.take_along_axis(flat, idx[..., None], -1)[..., 0]

    def towards_higher(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
        return 0.25 * np.sign(hi - lo)

    ni, ki = np.indices((n, k))
    left = heat[ni, ki, ys, np.maximum(xs - 1, 0)]
    right = heat[ni, ki, ys, np.minimum(xs + 1, w - 1)]
    up = heat[ni, ki, np.maximum(ys - 1, 0), xs]
    down = heat[ni, ki, np.minimum(ys + 1, h - 1), xs]
    x = xs + towards_higher(left, right) + offset
    y = ys + towards_higher(up, down) + offset
    return np.stack([x * input_size[0] / w, y * input_size[1] / h, peak], -1).astype(np.float64)


def decode_simcc(simcc_x: np.ndarray, simcc_y: np.ndarray, ratio: float) -> np.ndarray:
    """``(N, K, W*r)``, ``(N, K, H*r)`` -> ``(N, K, 3)`` x, y in crop input pixels, confidence."""
    x, y = simcc_x.argmax(-1) / ratio, simcc_y.argmax(-1) / ratio
    conf = np.minimum(simcc_x.max(-1), simcc_y.max(-1))
    return np.stack([x, y, conf], -1).astype(np.float64)


class TopDownEstimator(PoseEstimator):
    """Card layout ``top_down``: sections ``detector`` (YOLO layout) and ``crop``."""

    def __init__(
        self,
        weights: str | Path,
        device: str = "auto",
        score_threshold: float = 0.3,
        max_animals: int = 10,
        flip_test: bool = False,
        skeleton: Skeleton | str | Path | None = None,
        threads: int = DEFAULT_THREADS,
    ) -> None:
        super().__init__(score_threshold, max_animals, flip_test)
        card = adopt_card(self, weights, "top_down", device, skeleton)
        self.detector, self.crop = card.stages["detector"], card.stages["crop"]
        self.output = self.crop.options.get("output", "heatmap")
        if self.output not in ("heatmap", "simcc"):
            raise WeightsError(
                f"model card {str(card.path)!r}: crop.output {self.output!r} is not heatmap|simcc"
            )
        self.padding = float(self.crop.options.get("box_padding", 1.25))
        self.classes = int(self.detector.options.get("classes", 1))
        self.sessions = [
            make_session(stage.onnx, threads, str(self.device))
            for stage in (self.detector, self.crop)
        ]
        self.input_size = self.detector.input_size

    def _predict_raw(self, images: Sequence[np.ndarray]) -> list[Raw]:
        batch, fits = letterboxed(self.detector, images)
        (out,) = run_session(self.sessions[0], self.detector.normalise(batch))
        found = decode_yolo(
            out, self.classes, 0, self.score_threshold, self.max_animals, str(self.detector.onnx)
        )
        boxes = [to_image(r, s, off)[:2] for r, (s, off) in zip(found, fits, strict=True)]
        windows = [crop_windows(b, self.crop.input_size, self.padding) for b, _ in boxes]
        crops = [cut(im, w, self.crop) for im, ws in zip(images, windows, strict=True) for w in ws]
        k = len(self.keypoint_names)
        kp = np.zeros((0, k, 3))
        if crops:
            maps = run_session(self.sessions[1], self.crop.normalise(np.stack(crops)))
            kp = self._keypoints(maps)
        result, start = [], 0
        for (b, scores), ws in zip(boxes, windows, strict=True):
            mine = kp[start : start + len(b)].copy()
            start += len(b)
            mine[..., :2] = mine[..., :2] / ws[:, None, 2:3] + ws[:, None, :2]
            result.append((b, scores, mine))
        return result

    def _keypoints(self, maps: list[np.ndarray]) -> np.ndarray:
        k = len(self.keypoint_names)
        if self.output == "simcc":
            kp = decode_simcc(*maps[:2], float(self.crop.options.get("simcc_split_ratio", 2.0)))
        else:
            offset = float(self.crop.options.get("heatmap_offset", 0.0))
            kp = decode_heatmaps(maps[0], self.crop.input_size, offset)
        if kp.shape[1] != k:
            raise WeightsError(
                f"crop model {str(self.crop.onnx)!r} gives {kp.shape[1]} keypoints, the card "
                f"names {k}; check its keypoint_names and skeleton"
            )
        return kp
