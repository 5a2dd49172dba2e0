"""Fused 3D poses as rows (one per frame and identity), read from a bag or ``tracks3d.csv``.

:func:`load_poses` takes a bag holding ``/muppet3d/poses`` (the fusion node's
output, recorded; read with :func:`muppet3d_ros.eval.recorded.read_recorded_poses`)
or the offline pipeline's ``tracks3d.csv`` (``muppet3d eval --out DIR``; read with
:func:`muppet3d_ros.eval.report.read_tracks3d_csv`), and a skeleton: given, or
the shipped one whose keypoints the poses name.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from muppet3d_ros.bag.reader import BagError, BagReader
from muppet3d_ros.core.keypoints import Skeleton, SkeletonError
from muppet3d_ros.eval.recorded import POSES_TOPIC, read_recorded_poses
from muppet3d_ros.eval.report import read_tracks3d_csv
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.session import resolve_skeleton

TRACKS3D_FILE = "tracks3d.csv"
#: ``state`` of a row whose source does not record it (``tracks3d.csv``).
STATE_UNKNOWN = -1


@dataclass
class PoseRows:
    """Fused 3D poses, one row per frame and identity, sorted by stamp then id.

    Attributes:
        keypoint_names: ``(K,)`` names, the order of the arrays.
        stamps_ns: ``(R,)`` stamp of the frame set (its images' stamp).
        ids: ``(R,)`` global identity.
        state: ``(R,)`` 0 tentative, 1 confirmed, 2 coasting, :data:`STATE_UNKNOWN`.
        keypoints: ``(R, K, 3)`` metres in the world frame, NaN where missing.
        confidence: ``(R, K)`` in [0, 1], 0 where missing.
    """

    keypoint_names: tuple[str, ...]
    stamps_ns: np.ndarray
    ids: np.ndarray
    state: np.ndarray
    keypoints: np.ndarray
    confidence: np.ndarray

    def __post_init__(self) -> None:
        self.keypoint_names = tuple(self.keypoint_names)
        self.stamps_ns = np.asarray(self.stamps_ns, dtype=np.int64)
        self.ids = np.asarray(self.ids, dtype=np.int64)
        self.state = np.asarray(self.state, dtype=np.int64)
        R, K = len(self.stamps_ns), len(self.keypoint_names)
        self.keypoints = np.asarray(self.keypoints, dtype=np.float64).reshape(R, K, 3)
        self.confidence = np.asarray(self.confidence, dtype=np.float64).reshape(R, K)
        order = np.lexsort((self.ids, self.stamps_ns))
        for name in ("stamps_ns", "ids", "state", "keypoints", "confidence"):
            setattr(self, name, getattr(self, name)[order])

    def __len__(self) -> int:
        return len(self.stamps_ns)


def _names_in_bag(bag: Path, topic: str) -> list[str] | None:
    """The keypoint names the first message of ``topic`` declares (None: no message)."""
    with BagReader(bag) as reader:
        if topic not in reader.topics:
            raise InputError(
                f"bag {bag} has no {topic} topic (topics: {sorted(reader.topics)}); record the "
                "fusion node's output, or give the offline pipeline's tracks3d.csv"
            )
        for message in reader.messages(topics=[topic]):
            return list(reader.decode(message).keypoint_names)
    return None


def poses_from_bag(bag: Path, skeleton: Skeleton, topic: str = POSES_TOPIC) -> PoseRows:
    """Every animal of every AnimalPose3DArray on ``topic``, in ``skeleton``'s order."""
    try:
        frames = read_recorded_poses(bag, topic, skeleton)
    except SkeletonError as exc:
        raise InputError(f"bag {bag}, {topic}: {exc}") from None
    K = skeleton.num_keypoints

    def stack(field: str, shape: tuple[int, ...]) -> np.ndarray:
        parts = [getattr(p, field) for p in frames]
        return np.concatenate(parts) if parts else np.zeros((0, *shape))

    return PoseRows(
        skeleton.keypoints,
        np.concatenate([np.full(len(p.ids), p.stamp_ns) for p in frames] or [np.zeros(0)]),
        stack("ids", ()),
        stack("state", ()),
        stack("keypoints", (K, 3)),
        stack("confidence", (K,)),
    )


def poses_from_tracks3d(path: Path, skeleton: Skeleton) -> PoseRows:
    """The rows of a ``tracks3d.csv`` (its animals' states are not recorded there)."""
    try:
        tracks = read_tracks3d_csv(path, skeleton.keypoints)
    except ValueError as exc:
        raise InputError(str(exc)) from None
    f, m = np.nonzero(tracks.ids >= 0)
    return PoseRows(
        skeleton.keypoints,
        tracks.stamps_ns[f],
        tracks.ids[f, m],
        np.full(len(f), STATE_UNKNOWN),
        tracks.keypoints[f, m],
        tracks.confidence[f, m],
    )


def load_poses(
    path: str | Path, skeleton: str | Path | None = None, topic: str = POSES_TOPIC
) -> tuple[PoseRows, Skeleton]:
    """Poses from a bag, a ``tracks3d.csv`` or a folder holding one; and their skeleton."""
    path = Path(path)
    if path.is_dir() and (path / TRACKS3D_FILE).is_file():
        path = path / TRACKS3D_FILE
    if path.suffix == ".csv":
        if not path.is_file():
            raise InputError(f"{path} does not exist")
        names = list(dict.fromkeys(pd.read_csv(path, usecols=["keypoint"])["keypoint"]))
        chosen = resolve_skeleton(skeleton, names or None, str(path))
        return poses_from_tracks3d(path, chosen), chosen
    try:
        names = _names_in_bag(path, topic)
    except BagError as exc:
        raise InputError(str(exc)) from None
    chosen = resolve_skeleton(skeleton, names, f"bag {path}, {topic}")
    return poses_from_bag(path, chosen, topic), chosen
