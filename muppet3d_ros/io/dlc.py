"""DeepLabCut predictions and labels: ``.h5`` and ``.csv`` tables (through pandas).

DeepLabCut writes one table per video: rows are frames, columns a
``MultiIndex`` with levels ``scorer``, ``individuals`` (multi-animal projects
only), ``bodyparts`` and ``coords`` (``x``, ``y`` and, for predictions,
``likelihood``). The CSV form spells each level as one header row whose first
cell is the level's name. Predictions are indexed by frame number; labelled
frames (``CollectedData_*``) by image path, whose trailing number is the video
frame (DeepLabCut names extracted frames ``img<frame>.png``). Points without a
likelihood (labels) have confidence 1.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd

from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.predictions import Predictions

LEVELS = ("scorer", "individuals", "bodyparts", "coords")
COORDS = ("x", "y", "likelihood")


def _read_csv(path: Path) -> pd.DataFrame:
    with path.open(encoding="utf-8") as f:
        head = [f.readline().rstrip("\r\n").split(",") for _ in range(len(LEVELS))]
    levels = [row[0] for row in head]
    if "coords" not in levels:
        raise InputError(
            f"{path}: no 'coords' header row among the first rows {levels}; expected "
            "DeepLabCut's CSV layout (header rows scorer, [individuals,] bodyparts, coords)"
        )
    n_levels = levels.index("coords") + 1
    coords_row = head[n_levels - 1]
    n_index = next((i for i, v in enumerate(coords_row) if v in COORDS), len(coords_row))
    table = pd.read_csv(path, header=list(range(n_levels)), index_col=list(range(n_index)))
    table.columns = table.columns.set_names(levels[:n_levels])
    return table


def _frame_numbers(index: pd.Index, path: Path) -> np.ndarray:
    """Video frame of each row: the index itself, or the number ending each image's name."""
    values = index.get_level_values(-1)
    if pd.api.types.is_integer_dtype(values):
        return values.to_numpy(dtype=np.int64)
    frames = []
    for v in values:
        m = re.search(r"(\d+)\D*$", Path(str(v)).stem)
        if m is None:
            raise InputError(
                f"{path}: row {v!r} is neither a frame number nor an image named after its "
                "frame (img<frame>.png); cannot tell which video frame it labels"
            )
        frames.append(int(m.group(1)))
    return np.array(frames, dtype=np.int64)


def read_dlc(path: str | Path) -> Predictions:
    """A DeepLabCut ``.h5`` or ``.csv`` table as :class:`Predictions` (instances = individuals)."""
    path = Path(path)
    try:
        table = pd.read_hdf(path) if path.suffix == ".h5" else _read_csv(path)
    except (OSError, ValueError, KeyError, IndexError, TypeError) as exc:
        raise InputError(f"{path}: not a readable DeepLabCut table ({exc})") from exc
    if not isinstance(table, pd.DataFrame) or not isinstance(table.columns, pd.MultiIndex):
        raise InputError(
            f"{path}: columns are not DeepLabCut's levels {LEVELS}; expected a table written "
            "by DeepLabCut"
        )
    names = list(table.columns.names)
    if "bodyparts" not in names or "coords" not in names:
        raise InputError(f"{path}: column levels {names} lack 'bodyparts' and 'coords'")
    if "scorer" in names:
        scorers = table.columns.unique("scorer")
        if len(scorers) != 1:
            raise InputError(f"{path}: several scorers {list(scorers)}; keep one network's output")
        table = table.droplevel("scorer", axis=1)
    if "individuals" not in table.columns.names:
        table = pd.concat({"single_animal": table}, axis=1, names=["individuals"])
    individuals = list(table.columns.unique("individuals"))
    parts = {
        ind: list(table[ind].columns.unique("bodyparts")) for ind in individuals
    }  # per individual, in the file's order
    bodyparts = parts[individuals[0]]
    odd = [ind for ind in individuals if parts[ind] != bodyparts]
    if odd:
        raise InputError(
            f"{path}: individuals {odd} have other body parts than {individuals[0]!r} "
            f"({[parts[i] for i in odd]} vs {bodyparts}); unique body parts of multi-animal "
            "projects are not an animal's keypoints: drop them from the table"
        )
    frames = _frame_numbers(table.index, path)
    order = np.argsort(frames, kind="stable")

    def coord(c: str) -> np.ndarray:
        cols = pd.MultiIndex.from_product([individuals, bodyparts, [c]])
        return table.reindex(columns=cols).to_numpy(dtype=np.float64)[order]

    shape = (len(frames), len(individuals), len(bodyparts))
    xy = np.stack([coord("x").reshape(shape), coord("y").reshape(shape)], axis=-1)
    has_likelihood = "likelihood" in table.columns.unique("coords")
    conf = coord("likelihood").reshape(shape) if has_likelihood else np.ones(shape)
    return Predictions(tuple(bodyparts), frames[order], xy, conf, str(path))
