"""SLEAP labels (``.slp``) read through sleap-io: skeleton, labelled frames, instances, tracks.

A labelled frame's animals are its user-labelled instances, or its predicted
instances where no one labelled it (a proofread SLEAP project keeps both). A
point SLEAP marks invisible (or never placed) is missing: NaN in SLEAP,
visibility 0 here; every placed point is visible (2, COCO's code). An animal's
box is the extent of its placed points; an instance with fewer than two placed
points has no box and is left out, and counted.

The video an ``.slp`` names is looked for where it says, then (sleap-io does
this) under its file name beside the ``.slp``, as labels travel between
machines as a folder; else the error says where it was looked for.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import sleap_io as sio

from ..core.keypoints import Skeleton, SkeletonError, skeleton_from_dict

# Left/right spellings in node names, for labels that declare no symmetries;
# single lowercase letters are left out, they occur inside ordinary words.
_SIDE_TOKENS = (("left", "right"), ("Left", "Right"), ("LEFT", "RIGHT"), ("L", "R"))


@dataclass
class SlpFrame:
    """One labelled video frame: its animals' boxes, keypoints and SLEAP track numbers.

    Attributes:
        video: the sleap-io video the frame is in.
        frame_idx: the frame's index in that video.
        boxes: ``(N, 4)`` x1, y1, x2, y2 pixels (extent of the placed points).
        keypoints: ``(N, K, 3)`` x, y, v in the skeleton's order; v 2 placed, 0 missing (x, y NaN).
        track_ids: ``(N,)`` index into the labels' tracks, -1 for an instance without one.
    """

    video: sio.Video
    frame_idx: int
    boxes: np.ndarray
    keypoints: np.ndarray
    track_ids: np.ndarray

    def read(self) -> np.ndarray:
        """The frame as a BGR ``uint8`` image (grayscale videos repeated to three channels)."""
        try:
            image = np.asarray(self.video[self.frame_idx])
        except (IndexError, OSError, ValueError) as exc:
            raise ValueError(
                f"video {self.video.filename}: frame {self.frame_idx} cannot be read ({exc})"
            ) from exc
        if image.ndim == 2 or image.shape[2] == 1:
            return cv2.cvtColor(image.reshape(image.shape[:2]), cv2.COLOR_GRAY2BGR)
        return np.ascontiguousarray(image[..., 2::-1])  # sleap-io gives RGB


@dataclass
class SlpLabels:
    """The labelled frames of an ``.slp``, in video and frame order.

    Attributes:
        path: the ``.slp`` file.
        skeleton: the skeleton the keypoints are in.
        frames: the labelled frames.
        track_names: SLEAP's track names; ``SlpFrame.track_ids`` index them.
        skipped_instances: instances left out for having fewer than two placed points.
    """

    path: Path
    skeleton: Skeleton
    frames: list[SlpFrame]
    track_names: tuple[str, ...]
    skipped_instances: int


def load_slp(path: str | Path) -> sio.Labels:
    """The labels of ``path`` with every video found (see the module docstring)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"SLEAP labels {str(path)!r} do not exist; give an .slp file")
    try:
        labels = sio.load_slp(str(path))
    except (OSError, KeyError, ValueError) as exc:
        raise ValueError(f"{path}: not readable as SLEAP labels ({exc})") from exc
    # sleap-io itself falls back to the video's name beside the .slp.
    for video in labels.videos:
        if not video.exists():
            raise FileNotFoundError(
                f"{path}: its video {str(video.filename)!r} exists neither where the labels "
                f"say nor beside the .slp (in {path.parent}); put the video beside the .slp"
            )
    return labels


def _side_pairs(names: list[str]) -> list[tuple[str, str]]:
    """Pairs of node names that differ only by a left/right token (``wingL``/``wingR``)."""
    known = set(names)
    pairs = []
    for name in names:
        for left, right in _SIDE_TOKENS:
            at = name.find(left)
            while at >= 0:
                other = name[:at] + right + name[at + len(left) :]
                if other in known and (other, name) not in pairs and (name, other) not in pairs:
                    pairs.append((name, other))
                at = name.find(left, at + 1)
    return pairs


def slp_skeleton(labels: sio.Labels, source: str = "") -> Skeleton:
    """A :class:`Skeleton` from the labels' own: node names, edges and symmetries.

    Without symmetries, left/right pairs come from the names (``wingL``/``wingR``,
    ``Ear_left``/``Ear_right``). The anchor is the first node and the size priors
    are the defaults: give a skeleton file where those matter (3D fusion).
    """
    if len(labels.skeletons) != 1:
        raise SkeletonError(
            f"{source}: {len(labels.skeletons)} skeletons; train one skeleton at a time"
        )
    sk = labels.skeletons[0]
    names = list(sk.node_names)
    symmetric = [sorted(n.name for n in sym.nodes) for sym in sk.symmetries]
    flips = [list(pair) for pair in symmetric] if symmetric else _side_pairs(names)
    data = {
        "name": sk.name,
        "description": f"from the SLEAP labels {source}" if source else "from SLEAP labels",
        "keypoints": names,
        "edges": [list(edge) for edge in sk.edge_names],
        "flip_pairs": [list(pair) for pair in flips],
    }
    return skeleton_from_dict(data, source)


def read_slp(path: str | Path, skeleton: Skeleton | None = None) -> SlpLabels:
    """Every labelled frame of ``path``, keypoints in ``skeleton``'s order (the labels' own
    skeleton where None).

    Raises :class:`~muppet3d_ros.core.keypoints.SkeletonError` naming the file when
    the labels' node names are not the skeleton's keypoints.
    """
    path = Path(path)
    labels = load_slp(path)
    own = slp_skeleton(labels, str(path))
    skeleton = skeleton or own
    try:
        order = skeleton.reorder_index(own.keypoints)
    except SkeletonError as exc:
        raise SkeletonError(f"{path}: its nodes do not fit: {exc}") from exc
    tracks = list(labels.tracks)
    videos = list(labels.videos)
    frames, skipped = [], 0
    ordered = sorted(labels.labeled_frames, key=lambda f: (videos.index(f.video), f.frame_idx))
    for lf in ordered:
        instances = lf.user_instances or lf.predicted_instances
        points = np.array([inst.numpy() for inst in instances], np.float64)
        points = points.reshape(-1, own.num_keypoints, 2)[:, order]
        placed = np.isfinite(points).all(-1)
        keep = placed.sum(-1) >= 2
        skipped += int((~keep).sum())
        points, placed = points[keep], placed[keep]
        ids = [tracks.index(i.track) if i.track is not None else -1 for i in instances]
        with np.errstate(invalid="ignore"):
            lo, hi = np.nanmin(points, axis=1), np.nanmax(points, axis=1)
        keypoints = np.concatenate([points, np.where(placed, 2.0, 0.0)[..., None]], -1)
        frames.append(
            SlpFrame(
                video=lf.video,
                frame_idx=int(lf.frame_idx),
                boxes=np.concatenate([lo, hi], 1).reshape(-1, 4),
                keypoints=keypoints.reshape(-1, skeleton.num_keypoints, 3),
                track_ids=np.array(ids, np.int64)[keep],
            )
        )
    names = tuple(t.name for t in tracks)
    return SlpLabels(path, skeleton, frames, names, skipped)
