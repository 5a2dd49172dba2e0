"""Ultralytics YOLO exports: decoding their anchor layout, and a bottom-up pose estimator on it.

``yolo export format=onnx`` (YOLOv8 / YOLO11 detect and pose heads, ``nms=False``)
gives one output ``(B, 4 + nc + K*d, A)``: per anchor the box centre x, y,
width and height in input pixels, ``nc`` class scores (already sigmoid), and
for pose models K keypoints of ``d`` values, x and y in input pixels and, with
``d = 3``, a visibility (already sigmoid); COCO's 17 keypoints at 640x640 give
``(1, 56, 8400)``. The input is the letterboxed image (centred, padded with 114),
RGB, pixel / 255. Duplicates are removed here by non-maximum suppression at
IoU 0.7, Ultralytics' default.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import cv2
import numpy as np

from ..core.keypoints import Skeleton
from .base import PoseEstimator, WeightsError, as_skeleton, resolve_device
from .fast_pose import fit_into
from .model_card import ModelCard, Stage, load_card
from .onnx_backend import DEFAULT_THREADS, make_session, run_session

NMS_IOU = 0.7

Raw = tuple[np.ndarray, np.ndarray, np.ndarray]


def letterboxed(stage: Stage, images: Sequence[np.ndarray]) -> tuple[np.ndarray, list]:
    """``images`` fitted into ``stage``'s input as it letterboxes, and each one's
    ``(scale, (dx, dy))`` to map input pixels back."""
    fitted = [fit_into(im, stage.input_size, stage.pad_value, stage.centre) for im in images]
    return np.stack([f[0] for f in fitted]), [(s, off) for _, s, off in fitted]


def decode_yolo(
    out: np.ndarray,
    classes: int,
    num_keypoints: int,
    score_threshold: float,
    max_detections: int,
    what: str,
) -> list[Raw]:
    """``(B, 4 + classes + K*d, A)`` -> per image ``(boxes (N, 4) x1 y1 x2 y2, scores (N,),
    keypoints (N, K, 3))`` in input pixels, best first after NMS (keypoint confidence 1
    where the export has no visibility, ``d = 2``)."""
    rows = out.shape[1] - 4 - classes
    dims = rows // num_keypoints if num_keypoints else 0
    if out.ndim != 3 or rows < 0 or (num_keypoints and (dims not in (2, 3) or rows % dims)):
        raise WeightsError(
            f"{what}: output {list(out.shape)} is not the YOLO layout (B, 4 + {classes} classes"
            f" + {num_keypoints} keypoints x 2 or 3, anchors); check the card's classes and "
            "skeleton against the export"
        )
    result = []
    for pred in out.transpose(0, 2, 1):  # (A, rows)
        scores = pred[:, 4 : 4 + classes].max(1)
        keep = np.flatnonzero(scores >= score_threshold)
        pred, scores = pred[keep], scores[keep]
        xywh = pred[:, :4].astype(np.float64)
        boxes = np.concatenate([xywh[:, :2] - xywh[:, 2:] / 2, xywh[:, :2] + xywh[:, 2:] / 2], 1)
        tl_wh = np.concatenate([boxes[:, :2], xywh[:, 2:]], 1)
        picked = cv2.dnn.NMSBoxes(tl_wh.tolist(), scores.tolist(), score_threshold, NMS_IOU)
        picked = np.asarray(picked, int).reshape(-1)[:max_detections]
        kp = pred[picked, 4 + classes :].astype(np.float64)
        kp = kp.reshape(len(picked), num_keypoints, dims or 3)
        if dims == 2:
            kp = np.concatenate([kp, np.ones_like(kp[..., :1])], -1)
        result.append((boxes[picked], scores[picked].astype(np.float64), kp[..., :3]))
    return result


def to_image(raw: Raw, scale: float, offset: tuple[int, int]) -> Raw:
    """Boxes and keypoints from input pixels back to image pixels."""
    boxes, scores, kp = raw
    d = np.asarray(offset, np.float64)
    kp = kp.copy()
    kp[..., :2] = (kp[..., :2] - d) / scale
    return (boxes - np.tile(d, 2)) / scale, scores, kp


def adopt_card(
    estimator: PoseEstimator,
    weights: str | Path,
    layout: str,
    device: str,
    skeleton: Skeleton | str | Path | None,
) -> ModelCard:
    """``weights``' model card, which must be of ``layout``; ``estimator`` takes its
    device, its keypoint names and its skeleton (or ``skeleton``), checked against
    each other."""
    card = load_card(weights)
    if card.layout != layout:
        raise WeightsError(
            f"model card {str(card.path)!r} has layout {card.layout!r}, not {layout!r}"
        )
    estimator.device = resolve_device(device)
    estimator.keypoint_names = card.keypoint_names
    estimator.skeleton = as_skeleton(skeleton, card.skeleton)
    estimator.check_keypoint_order(f"model card {str(card.path)!r}")
    return card


class YoloPoseEstimator(PoseEstimator):
    """A bottom-up YOLO-pose export (card layout ``yolo_pose``), all images in one run."""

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
        card = adopt_card(self, weights, "yolo_pose", device, skeleton)
        self.stage = card.stages["model"]
        self.classes = int(self.stage.options.get("classes", 1))
        self.session = make_session(self.stage.onnx, threads, str(self.device))
        self.input_size = self.stage.input_size

    def _predict_raw(self, images: Sequence[np.ndarray]) -> list[Raw]:
        batch, fits = letterboxed(self.stage, images)
        (out,) = run_session(self.session, self.stage.normalise(batch))
        raw = decode_yolo(
            out,
            self.classes,
            len(self.keypoint_names),
            self.score_threshold,
            self.max_animals,
            str(self.stage.onnx),
        )
        return [to_image(r, s, off) for r, (s, off) in zip(raw, fits, strict=True)]
