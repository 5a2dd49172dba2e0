"""SLEAP predictions and labels: ``.slp`` files (through sleap-io) and ``.analysis.h5`` exports.

A ``.slp`` frame may hold hand-labelled instances and the predictions they
were corrected from; the labelled one is kept and the prediction it replaced is
not. Hand-labelled points have confidence 1, predicted ones their score.

An analysis file (SLEAP's "Export Analysis HDF5") stores, as written by SLEAP,
``tracks`` ``(tracks, 2, nodes, frames)``, ``point_scores`` ``(tracks, nodes,
frames)``, ``track_occupancy`` ``(frames, tracks)`` and ``node_names``; NaN
where a point is missing. Every frame from 0 to the last one it covers is a row.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.predictions import Predictions


def read_slp(path: str | Path) -> Predictions:
    """The instances of a SLEAP labels file (one video) as :class:`Predictions`."""
    import sleap_io

    path = Path(path)
    try:
        labels = sleap_io.load_slp(str(path), open_videos=False)
    except (OSError, KeyError, ValueError) as exc:
        raise InputError(f"{path}: not a readable SLEAP .slp file ({exc})") from exc
    if len(labels.videos) > 1:
        raise InputError(
            f"{path}: labels of {len(labels.videos)} videos; a camera's folder needs the labels "
            "of its own video only (split the project per video in SLEAP)"
        )
    if len(labels.skeletons) != 1:
        raise InputError(
            f"{path}: {len(labels.skeletons)} skeletons; expected exactly one for all instances"
        )
    names = tuple(labels.skeletons[0].node_names)
    by_frame: dict[int, list[np.ndarray]] = {}
    for lf in labels.labeled_frames:
        for inst in [*lf.user_instances, *lf.unused_predictions]:
            if isinstance(inst, sleap_io.PredictedInstance):
                xys = inst.numpy(scores=True)
            else:
                xy = inst.numpy()
                xys = np.concatenate([xy, np.isfinite(xy[:, :1]).astype(np.float64)], axis=1)
            by_frame.setdefault(int(lf.frame_idx), []).append(xys)
    frames = np.array(sorted(by_frame), dtype=np.int64)
    n = max((len(v) for v in by_frame.values()), default=0)
    table = np.full((len(frames), n, len(names), 3), np.nan)
    for row, f in enumerate(frames):
        instances = by_frame[int(f)]
        table[row, : len(instances)] = instances
    return Predictions(names, frames, table[..., :2], table[..., 2], str(path))


def read_analysis_h5(path: str | Path) -> Predictions:
    """A SLEAP analysis HDF5 file as :class:`Predictions` (one row per frame)."""
    import h5py

    path = Path(path)
    try:
        with h5py.File(path, "r") as f:
            missing = [k for k in ("tracks", "node_names") if k not in f]
            if missing:
                raise InputError(
                    f"{path}: no {missing} dataset; expected SLEAP's analysis HDF5 export "
                    "(File > Export Analysis HDF5)"
                )
            tracks = np.asarray(f["tracks"], dtype=np.float64)  # (N, 2, K, F)
            names = tuple(n.decode() if isinstance(n, bytes) else str(n) for n in f["node_names"])
            scores = (
                np.asarray(f["point_scores"], dtype=np.float64)  # (N, K, F)
                if "point_scores" in f
                else np.isfinite(tracks[:, 0]).astype(np.float64)
            )
            occupied = (
                np.asarray(f["track_occupancy"], dtype=bool).T  # (N, F)
                if "track_occupancy" in f
                else np.isfinite(tracks[:, 0]).any(axis=1)
            )
    except OSError as exc:
        raise InputError(f"{path}: not a readable HDF5 file ({exc})") from exc
    if tracks.ndim != 4 or tracks.shape[1] != 2 or tracks.shape[2] != len(names):
        raise InputError(
            f"{path}: 'tracks' has shape {tracks.shape}; expected (tracks, 2, {len(names)} nodes, "
            "frames) as SLEAP writes it"
        )
    points = tracks.transpose(3, 0, 2, 1).copy()  # (F, N, K, 2)
    points[~occupied.T] = np.nan
    return Predictions(
        names, np.arange(points.shape[0]), points, scores.transpose(2, 0, 1), str(path)
    )
