"""Ground truth carried in a bag (``/ground_truth/poses``, ``/<cam>/ground_truth/detections``),
and predictions placed on its frames.

Frames are the ground-truth 3D messages in stamp order. A prediction belongs to
the frame whose stamp is nearest, if within half a frame period; anything else
is left out and counted.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..bag.reader import BagReader
from ..core.detections import Detections
from ..core.keypoints import PIGEON, Skeleton
from .report import Tracks3D, View2D

GT_POSES_TOPIC = "/ground_truth/poses"


def gt_detections_topic(camera: str) -> str:
    return f"/{camera}/ground_truth/detections"


def _stamp(msg: object) -> int:
    s = msg.header.stamp  # type: ignore[attr-defined]
    return int(s.sec) * 1_000_000_000 + int(s.nanosec)


@dataclass
class CameraTruth:
    """One camera's 2D ground truth on the bag's frames (slots = :attr:`BagTruth.ids`)."""

    keypoints: np.ndarray  # (F, A, K, 2) pixels, NaN where missing
    boxes: np.ndarray  # (F, A, 4) x1, y1, x2, y2, NaN where absent


@dataclass
class BagTruth:
    """The ground truth of a simulated (or annotated) bag."""

    stamps_ns: np.ndarray  # (F,)
    ids: np.ndarray  # (A,)
    poses3d: np.ndarray  # (F, A, K, 3) metres, NaN where absent
    cameras: dict[str, CameraTruth] = field(default_factory=dict)

    @property
    def period_ns(self) -> int:
        return int(np.median(np.diff(self.stamps_ns))) if len(self.stamps_ns) > 1 else 1

    def frame_of(self, stamps_ns: np.ndarray) -> np.ndarray:
        """Frame index of each stamp, -1 where no frame is within half a period."""
        stamps = np.asarray(stamps_ns, dtype=np.int64)
        if not len(self.stamps_ns):
            return np.full(len(stamps), -1)
        pos = np.clip(np.searchsorted(self.stamps_ns, stamps), 1, len(self.stamps_ns) - 1)
        left, right = (
            self.stamps_ns[pos - 1],
            self.stamps_ns[np.minimum(pos, len(self.stamps_ns) - 1)],
        )
        nearest = np.where(np.abs(stamps - left) <= np.abs(right - stamps), pos - 1, pos)
        if len(self.stamps_ns) == 1:
            nearest = np.zeros(len(stamps), dtype=np.int64)
        ok = np.abs(self.stamps_ns[nearest] - stamps) * 2 <= self.period_ns
        return np.where(ok, nearest, -1)


def read_bag_truth(
    path: Path, cameras: Sequence[str] = (), skeleton: Skeleton = PIGEON
) -> BagTruth:
    """The bag's ground truth in ``skeleton``'s keypoint order, taken by the names the
    messages carry; ``ValueError`` when it has no ``/ground_truth/poses`` or other names."""
    with BagReader(path) as reader:
        if GT_POSES_TOPIC not in reader.topics:
            raise ValueError(
                f"bag {path} has no {GT_POSES_TOPIC} topic, so there is nothing to score against "
                "(simulated bags carry it; see `muppet3d sim --help`)"
            )
        frames = [reader.decode(m) for m in reader.messages(topics=[GT_POSES_TOPIC])]
        stamps = np.array([_stamp(m) for m in frames], dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        frames, stamps = [frames[i] for i in order], stamps[order]
        ids = np.unique([int(a.id) for m in frames for a in m.animals]).astype(np.int64)
        slot = {int(i): s for s, i in enumerate(ids)}
        K = skeleton.num_keypoints
        poses = np.full((len(frames), len(ids), K, 3), np.nan)
        for f, msg in enumerate(frames):
            index = skeleton.reorder_index(list(msg.keypoint_names))
            for a in msg.animals:
                kp = np.array([(p.x, p.y, p.z) for p in a.keypoints], dtype=np.float64)
                poses[f, slot[int(a.id)]] = kp[index]
        truth = BagTruth(stamps, ids, poses)
        for cam in cameras:
            topic = gt_detections_topic(cam)
            if topic not in reader.topics:
                continue
            kps = np.full((len(frames), len(ids), K, 2), np.nan)
            boxes = np.full((len(frames), len(ids), 4), np.nan)
            for message in reader.messages(topics=[topic]):
                msg = reader.decode(message)
                f = int(truth.frame_of(np.array([_stamp(msg)]))[0])
                if f < 0:
                    continue
                index = skeleton.reorder_index(list(msg.keypoint_names))
                for d in msg.detections:
                    s = slot.get(int(d.track_id))
                    if s is None:
                        continue
                    xy = np.array([(k.x, k.y) for k in d.keypoints], dtype=np.float64)
                    kps[f, s] = xy[index]
                    boxes[f, s] = (d.x1, d.y1, d.x2, d.y2)
            truth.cameras[cam] = CameraTruth(kps, boxes)
    return truth


def place_tracks3d(truth: BagTruth, tracks: Tracks3D) -> tuple[np.ndarray, np.ndarray, int]:
    """Predicted keypoints ``(F, M, K, 3)`` and ids ``(F, M)`` on the truth's frames.

    Returns also how many predicted frames fell on no ground-truth frame.
    """
    F, M = len(truth.stamps_ns), tracks.ids.shape[1]
    kp = np.full((F, M, *tracks.keypoints.shape[2:]), np.nan)
    ids = np.full((F, M), -1, dtype=np.int64)
    frame = truth.frame_of(tracks.stamps_ns)
    ok = frame >= 0
    kp[frame[ok]] = tracks.keypoints[ok]
    ids[frame[ok]] = tracks.ids[ok]
    return kp, ids, int((~ok).sum())


def view2d(truth: BagTruth, camera: str, tracks: Sequence[Detections]) -> View2D:
    """A camera's 2D ground truth with its tracked detections on the same frames."""
    gt = truth.cameras[camera]
    F = len(truth.stamps_ns)
    M = max((len(d) for d in tracks), default=0)
    kp = np.full((F, M, gt.keypoints.shape[2], 2), np.nan)
    boxes = np.full((F, M, 4), np.nan)
    track_ids = np.full((F, M), -1, dtype=np.int64)
    frames = truth.frame_of(np.array([d.stamp_ns for d in tracks], dtype=np.int64))
    for f, det in zip(frames.tolist(), tracks, strict=True):
        if f < 0 or not len(det):
            continue
        n = len(det)
        kp[f, :n] = det.keypoints[:, :, :2]
        boxes[f, :n] = det.boxes
        track_ids[f, :n] = det.track_ids
    return View2D(gt.keypoints, gt.boxes, truth.ids, kp, boxes, track_ids)
