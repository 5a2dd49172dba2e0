"""3D points another tool triangulated from the same recording, to compare ours against.

Not ground truth: Anipose's and DeepFly3D's outputs are triangulations of the
same (or similar) 2D labels, so the distance to them says how far two methods
agree, not how accurate either is. Read formats:

- Anipose / sleap-anipose ``points3d.h5``: dataset ``tracks``, frames x tracks x
  nodes x 3, in the calibration's unit (millimetres unless its ``[metadata]
  unit_scale`` says otherwise), NaN where missing.
- DeepFly3D ``df3d_result.pkl``: its ``points3d``, frames x points x 3 (one
  animal), read with the importer's reader
  (:func:`~muppet3d_ros.io.deepfly3d.read_deepfly3d`, which knows its unit).

Keypoints are in the skeleton's order, as both tools write the labelling's
nodes; frame ``i`` of the reference is the ``i``-th capture of the recording.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.keypoints import Skeleton
from ..io.errors import InputError

#: Metres per unit of Anipose's points when its calibration does not say (millimetres).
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


def _deepfly3d(path: Path, skeleton: Skeleton) -> tuple[np.ndarray, float]:
    from ..io.deepfly3d import UNIT_SCALE, read_deepfly3d

    return read_deepfly3d(path, skeleton.keypoints).points3d[:, None], UNIT_SCALE


def load_reference(
    path: str | Path, skeleton: Skeleton, unit_scale: float = DEFAULT_UNIT_SCALE
) -> Reference3D:
    """The reference 3D points of ``path`` (``.h5``: Anipose, ``.pkl``: DeepFly3D) in metres.

    ``unit_scale`` (metres per unit) is Anipose's; DeepFly3D's unit is its reader's.
    """
    path = Path(path)
    if not path.is_file():
        raise ReferenceFileError(
            f"reference {path} does not exist; give Anipose's points3d.h5 or a df3d_result.pkl"
        )
    if not (np.isfinite(unit_scale) and unit_scale > 0):
        raise ReferenceFileError(
            f"reference unit scale {unit_scale!r}: expected metres per unit > 0"
        )
    try:
        if path.suffix in (".h5", ".hdf5"):
            points = _anipose(path) * unit_scale
        elif path.suffix == ".pkl":
            points, unit_scale = _deepfly3d(path, skeleton)
        else:
            raise ReferenceFileError(
                f"reference {path}: unknown format {path.suffix!r}; expected Anipose's .h5 "
                "or DeepFly3D's .pkl"
            )
    except (OSError, InputError) as exc:
        raise ReferenceFileError(f"reference {path} could not be read: {exc}") from exc
    if points.shape[2] != skeleton.num_keypoints:
        raise ReferenceFileError(
            f"reference {path} has {points.shape[2]} keypoints per animal but skeleton "
            f"{skeleton.name!r} has {skeleton.num_keypoints}; pass the skeleton of the labelling "
            "it was triangulated from (--skeleton)"
        )
    return Reference3D(points, str(path), unit_scale)
