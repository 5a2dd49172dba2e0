"""Flip test: a pose model's detections of an image merged with those of its mirror.

Averaging the predictions for an image and its horizontal mirror is standard at
test time for 2D pose models (Xiao et al. 2018, "Simple Baselines for Human Pose
Estimation"; HRNet, Sun et al. 2019, average the two heatmaps). Here the merge is
of decoded detections, so it serves any model behind the estimator interface:
the mirror's detections are mapped back (x -> width - x, left and right
keypoints swapped as the skeleton's ``flip_pairs`` say), paired with the image's
by box IoU, and averaged.

An animal found in the image but not in its mirror keeps its detection as it is;
one found only in the mirror is dropped, so the flip test never adds animals.
"""

from __future__ import annotations

import numpy as np

from .detections import Detections
from .keypoints import PIGEON, Skeleton, SkeletonError
from .sort import associate, iou_matrix

# Boxes of one animal in an image and in its mirror overlap almost entirely;
# 0.5 is the usual "same object" IoU (PASCAL VOC, COCO's AP50).
MIN_IOU = 0.5


def mirror(image: np.ndarray) -> np.ndarray:
    """``image`` mirrored left to right (a new contiguous array)."""
    return np.ascontiguousarray(image[:, ::-1])


def mirror_labels(
    boxes: np.ndarray, keypoints: np.ndarray, width: float, skeleton: Skeleton = PIGEON
) -> tuple[np.ndarray, np.ndarray]:
    """Boxes ``(N, 4)`` and keypoints ``(N, K, >=2)`` in ``skeleton``'s order of an image
    ``width`` pixels wide, as they are in its mirror (new arrays; mirroring twice gives
    them back).

    Pixel coordinates have their origin at the left edge of the image, so a
    mirrored ``x`` is ``width - x``; left and right keypoints (the skeleton's
    ``flip_pairs``) trade places.
    """
    keypoints = np.array(keypoints, dtype=np.float64)
    if keypoints.ndim != 3 or keypoints.shape[1] != skeleton.num_keypoints:
        raise SkeletonError(
            f"keypoints of shape {keypoints.shape} do not fit skeleton {skeleton.name!r} "
            f"({skeleton.num_keypoints} keypoints); mirror them with the skeleton they follow"
        )
    mirrored_boxes = np.array(boxes, dtype=np.float64)
    mirrored_boxes[:, [0, 2]] = width - mirrored_boxes[:, [2, 0]]
    mirrored_keypoints = keypoints[:, skeleton.flip_index]
    mirrored_keypoints[..., 0] = width - mirrored_keypoints[..., 0]
    return mirrored_boxes, mirrored_keypoints


def unmirror(det: Detections, width: int, skeleton: Skeleton = PIGEON) -> Detections:
    """Detections of a mirrored image of ``width`` pixels, in the original image's pixels.

    ``det``'s keypoints must be in ``skeleton``'s order (its left/right pairs are swapped).
    """
    if tuple(det.keypoint_names) != skeleton.keypoints:
        raise SkeletonError(
            f"detections in the order {list(det.keypoint_names)} cannot be unmirrored with "
            f"skeleton {skeleton.name!r} {list(skeleton.keypoints)}; reorder them first"
        )
    boxes, keypoints = mirror_labels(det.boxes, det.keypoints, width, skeleton)
    return Detections(
        boxes,
        det.scores.copy(),
        keypoints,
        image_size=det.image_size,
        keypoint_names=det.keypoint_names,
    )


def merge(det: Detections, mirrored: Detections) -> Detections:
    """``det`` with each animal averaged with its match in ``mirrored`` (already unmirrored).

    Boxes, scores and keypoint confidences are the two passes' means. Keypoint
    positions are the mean where both passes place the keypoint, else the one
    that does; a keypoint placed by one pass only gets half its confidence,
    since the other pass's confidence for it is 0.
    """
    pairs = associate(iou_matrix(det.boxes, mirrored.boxes), MIN_IOU)
    boxes, scores, keypoints = det.boxes.copy(), det.scores.copy(), det.keypoints.copy()
    if len(pairs):
        i, j = pairs[:, 0], pairs[:, 1]
        boxes[i] = (det.boxes[i] + mirrored.boxes[j]) / 2
        scores[i] = (det.scores[i] + mirrored.scores[j]) / 2
        a, b = det.keypoints[i], mirrored.keypoints[j]
        placed_a = np.isfinite(a[..., :2]).all(-1, keepdims=True)
        placed_b = np.isfinite(b[..., :2]).all(-1, keepdims=True)
        xy = np.where(placed_a & placed_b, (a[..., :2] + b[..., :2]) / 2, a[..., :2])
        keypoints[i, :, :2] = np.where(~placed_a & placed_b, b[..., :2], xy)
        conf_a = np.where(placed_a[..., 0], a[..., 2], 0.0)
        conf_b = np.where(placed_b[..., 0], b[..., 2], 0.0)
        keypoints[i, :, 2] = (conf_a + conf_b) / 2
    return Detections(
        boxes, scores, keypoints, image_size=det.image_size, keypoint_names=det.keypoint_names
    )
