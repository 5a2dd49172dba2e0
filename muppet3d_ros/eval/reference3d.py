"""3D points another tool triangulated from the same recording, to compare ours against.

Not ground truth: Anipose's and DeepFly3D's outputs are triangulations of the
same (or similar) 2D labels, so the distance to them says how far two methods
agree, not how accurate either is. Read formats:

- Anipose / sleap-anipose ``points3d.h5``: dataset ``tracks``, frames x tracks x
  nodes x 3, in the calibration's unit (millimetres unless its ``[metadata]
  unit_scale`` says otherwise), NaN where missing.
- DeepFly3D ``df3d_result.pkl``: key ``points3d``, frames x points x 3 (one
  animal), in millimetres.

Keypoints are in the skeleton's order, as both tools write the labelling's
nodes; frame ``i`` of the reference is the ``i``-th capture of the recording.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.calibration import _NumpyUnpickler
from ..core.keypoints import Skeleton

#: Metres per unit of either format's default unit (millimetres).
DEFAULT_UNIT_SCALE = 0.001


class ReferenceFileError(ValueError):
    """A reference file that cannot be read or does not fit the skeleton; the text says why."""


@dataclass
class Reference3D:
    """``points``: ``(F, T, K, 3)`` metres (frames, tracks, keypoints), NaN where missing."""

    points: np.ndarray
    source: str
    unit_scale: float


def _anipose(path: Path) -> np.ndarray:
    import h5py

    with h5py.File(path, "r") as f:
        if "tracks" not in f:
            raise ReferenceFileError(
                f"{path}: no 'tracks' dataset (datasets: {sorted(f)}); expected Anipose's "
                "points3d.h5 (frames x tracks x nodes x 3)"
            )
        points = np.asarray(f["tracks"], dtype=np.float64)
    if points.ndim != 4 or points.shape[-1] != 3:
        raise ReferenceFileError(
            f"{path}: 'tracks' has shape {points.shape}; expected frames x tracks x nodes x 3"
        )
    return points


def _deepfly3d(path: Path) -> np.ndarray:
    with open(path, "rb") as f:
        data = _NumpyUnpickler(f).load()
    if not isinstance(data, dict) or "points3d" not in data:
        keys = sorted(map(str, data)) if isinstance(data, dict) else type(data).__name__
        raise ReferenceFileError(f"{path}: no 'points3d' entry ({keys}); expected df3d_result.pkl")
    points = np.asarray(data["points3d"], dtype=np.float64)
    if points.ndim != 3 or points.shape[-1] != 3:
        raise ReferenceFileError(
            f"{path}: 'points3d' has shape {points.shape}; expected frames x points x 3"
        )
    return points[:, None]


def load_reference(
    path: str | Path, skeleton: Skeleton, unit_scale: float = DEFAULT_UNIT_SCALE
) -> Reference3D:
    """The reference 3D points of ``path`` (``.h5``: Anipose, ``.pkl``: DeepFly3D) in metres."""
    path = Path(path)
    if not path.is_file():
        raise ReferenceFileError(
            f"reference {path} does not exist; give Anipose's points3d.h5 or a df3d_result.pkl"
        )
    if not (np.isfinite(unit_scale) and unit_scale > 0):
        raise ReferenceFileError(
            f"reference unit scale {unit_scale!r}: expected metres per unit > 0"
        )
    readers = {".h5": _anipose, ".hdf5": _anipose, ".pkl": _deepfly3d}
    if path.suffix not in readers:
        raise ReferenceFileError(
            f"reference {path}: unknown format {path.suffix!r}; expected {sorted(readers)}"
        )
    try:
        points = readers[path.suffix](path)
    except (OSError, EOFError, pickle.UnpicklingError) as exc:
        raise ReferenceFileError(f"reference {path} could not be read: {exc}") from exc
    if points.shape[2] != skeleton.num_keypoints:
        raise ReferenceFileError(
            f"reference {path} has {points.shape[2]} keypoints per animal but skeleton "
            f"{skeleton.name!r} has {skeleton.num_keypoints}; pass the skeleton of the labelling "
            "it was triangulated from (--skeleton)"
        )
    return Reference3D(points * unit_scale, str(path), unit_scale)
