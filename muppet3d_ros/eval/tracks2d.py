"""Per-view tracking scored against the identities of a SLEAP project's tracks.

The per-camera tracking stage (:class:`~muppet3d_ros.core.sort.CameraTracker`:
validation against the skeleton, then SORT) runs over the frames of one video,
stamped with their frame numbers, on detections from a pose model or on the labels' own
instances with their track numbers removed. Its tracks are scored against the
labels' tracks with py-motmetrics and TrackEval (:func:`~muppet3d_ros.eval.mot.
evaluate_mot2d`: boxes matched at IoU 0.5; MOTA, IDF1, ID switches, HOTA).

A box is the extent of an animal's keypoints, for the labels and the truth alike
(a model's box is its own). SORT steps once per frame it is given, so the frames
should be consecutive; :func:`frame_gaps` counts where they are not. Instances
without a track are not in the truth (their detections still are tracked, and
count as false positives if matched to nothing).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from ..core.detections import Detections
from ..core.keypoints import Skeleton
from ..core.sort import CameraTracker, SortConfig
from .mot import Tracks, boxes_xyxy_to_xywh, evaluate_mot2d

if TYPE_CHECKING:
    from ..models.sleap_labels import SlpFrame

#: The figures a tracking comparison reports (names as :func:`evaluate_mot2d` gives them).
HEADLINE = (
    "MOTA",
    "IDF1",
    "IDS",
    "HOTA",
    "DetA",
    "AssA",
    "Frag",
    "MT",
    "ML",
    "recall",
    "precision",
    "num_gt_tracks",
)


def truth_tracks(frames: Sequence[SlpFrame]) -> Tracks:
    """The labels' tracks as MOT rows: frame index, track number, box ``x, y, w, h``."""
    rows = [
        (f.frame_idx, t, box)
        for f in frames
        for t, box in zip(f.track_ids, f.boxes, strict=True)
        if t >= 0
    ]
    return Tracks(
        np.array([r[0] for r in rows], np.int64),
        np.array([r[1] for r in rows], np.int64),
        boxes_xyxy_to_xywh(np.array([r[2] for r in rows], np.float64).reshape(-1, 4)),
        None,
    )


def labels_as_detections(frame: SlpFrame, skeleton: Skeleton) -> Detections:
    """A labelled frame's instances as detections without track ids: score 1, each placed
    keypoint with confidence 1, missing ones NaN with confidence 0."""
    kp = frame.keypoints.copy()
    placed = kp[..., 2] > 0
    kp[..., 2] = placed
    kp[~placed, :2] = np.nan
    return Detections(frame.boxes, np.ones(len(frame.boxes)), kp, keypoint_names=skeleton.keypoints)


def run_sort(
    detections: Sequence[Detections],
    frame_idx: Sequence[int],
    skeleton: Skeleton,
    config: SortConfig | None = None,
) -> tuple[Tracks, int]:
    """Track one video's per-frame detections; returns the tracks as MOT rows and the
    number of detections the validation refused (they are not tracked)."""
    if len(detections) != len(frame_idx):
        raise ValueError(f"{len(detections)} detection frames but {len(frame_idx)} frame indices")
    tracker = CameraTracker(config, skeleton)
    frames, ids, boxes, rejected = [], [], [], 0
    for det, f in zip(detections, frame_idx, strict=True):
        step = tracker.step(replace(det, stamp_ns=int(f)))
        if step.tracks is None or step.reset:
            raise ValueError(f"frame {f} is not after the frame before it; give frames in order")
        rejected += len(step.rejected)
        out = step.tracks
        frames += [int(f)] * len(out)
        ids += out.track_ids.tolist()
        boxes.append(out.boxes)
    data = boxes_xyxy_to_xywh(np.concatenate(boxes).reshape(-1, 4)) if boxes else np.zeros((0, 4))
    return Tracks(np.array(frames, np.int64), np.array(ids, np.int64), data, None), rejected


def frame_gaps(frame_idx: Sequence[int]) -> int:
    """How many times the frame index jumps by more than one (SORT sees no time pass there)."""
    return int((np.diff(np.asarray(frame_idx)) > 1).sum())


def score_tracks(gt: Tracks, pred: Tracks) -> dict[str, float | int]:
    """The :data:`HEADLINE` figures of ``pred`` against ``gt`` (2D, IoU 0.5)."""
    result = evaluate_mot2d(gt, pred)
    return {key: result[key] for key in HEADLINE}
