"""Fused 3D poses as a CSV table: one row per frame and identity.

Columns: ``stamp`` (seconds, the frame's image stamp, written exactly to the
nanosecond), ``id``, ``state`` (0 tentative, 1 confirmed, 2 coasting; empty
where the source did not record it), then per keypoint ``<name>_x``,
``<name>_y``, ``<name>_z`` (metres, world frame) and ``<name>_conf`` (0 to 1).
A missing coordinate is an empty cell, which spreadsheets, pandas, R and
MATLAB all read as missing.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.poses import STATE_UNKNOWN, PoseRows

AXES = ("x", "y", "z")


def _stamp_text(stamp_ns: int) -> str:
    sec, nsec = divmod(int(stamp_ns), 1_000_000_000)
    return f"{sec}.{nsec:09d}"


def _stamp_ns(text: str) -> int:
    sec, _, frac = text.strip().partition(".")
    return int(sec) * 1_000_000_000 + int((frac + "0" * 9)[:9])


def columns(keypoint_names: tuple[str, ...]) -> list[str]:
    """The table's header for these keypoints."""
    per = [f"{n}_{c}" for n in keypoint_names for c in (*AXES, "conf")]
    return ["stamp", "id", "state", *per]


def write_poses_csv(rows: PoseRows, path: str | Path) -> None:
    """Write ``rows`` as the CSV table described in the module docstring."""
    K = len(rows.keypoint_names)
    values = np.concatenate([rows.keypoints, rows.confidence[..., None]], axis=-1)
    table = pd.DataFrame(values.reshape(len(rows), K * 4), columns=columns(rows.keypoint_names)[3:])
    table.insert(0, "stamp", [_stamp_text(s) for s in rows.stamps_ns])
    table.insert(1, "id", rows.ids)
    state = pd.array(rows.state, dtype="Int64")
    state[rows.state == STATE_UNKNOWN] = pd.NA
    table.insert(2, "state", state)
    table.to_csv(path, index=False, na_rep="", float_format="%.9g")


def read_poses_csv(path: str | Path) -> PoseRows:
    """Read a table written by :func:`write_poses_csv`."""
    path = Path(path)
    table = pd.read_csv(path, dtype={"stamp": str})
    head = list(table.columns)
    if head[:3] != ["stamp", "id", "state"] or (len(head) - 3) % 4:
        raise InputError(
            f"{path}: header {head[:6]}... is not stamp, id, state and 4 columns per keypoint"
        )
    names = tuple(c[: -len("_x")] for c in head[3::4])
    if head != columns(names):
        raise InputError(f"{path}: keypoint columns are not <name>_x, _y, _z, _conf per keypoint")
    values = table[head[3:]].to_numpy(dtype=np.float64).reshape(len(table), len(names), 4)
    return PoseRows(
        names,
        np.array([_stamp_ns(s) for s in table["stamp"]], dtype=np.int64),
        table["id"].to_numpy(dtype=np.int64),
        table["state"].fillna(STATE_UNKNOWN).to_numpy(dtype=np.int64),
        values[..., :3],
        values[..., 3],
    )
