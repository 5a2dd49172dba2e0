"""MOTChallenge files and multi-object tracking metrics (py-motmetrics and TrackEval).

Files:
    2D: ``frame,id,x,y,w,h,conf,-1,-1,-1`` (box top-left corner and size in pixels).
    3D: ``frame,id,x,y,z`` (bottom keel, metres in the world frame).
Frames are 1-based in the files, as MOTChallenge; in memory they are 0-based.

Metrics come from the field's own tools, run in-process on numpy arrays:

- py-motmetrics: MOTA, MOTP, IDF1, IDS, Frag, MT, ML (and recall, precision).
  2D uses IoU distance with a 0.5 limit; 3D uses
  ``motmetrics.distances.norm2squared_matrix`` with a squared gate (30 mm by
  default, as the 3D-MuPPET paper), so motmetrics' MOTP in 3D is a mean
  *squared* distance in m^2 (reported as ``motp_distance``).
- TrackEval: HOTA, DetA, AssA (and its CLEAR and Identity for cross-checks),
  fed with the data dict its metric classes take. Similarity is IoU in 2D and
  ``max(0, 1 - d / gate)`` in 3D; TrackEval's CLEAR and Identity then match a
  pair when the similarity is at least their threshold: 0.5 IoU in 2D (the
  same rule as motmetrics), and any similarity above zero (d < gate) in 3D.

Both ``evaluate_*`` return the figures under the paper's names (``HOTA, DetA,
AssA, MOTA, MOTP, IDF1, IDS, Frag, MT, ML``), each tool's own output, and
``matches``: an ``(M, 3)`` int array ``frame, gt_id, pred_id`` of motmetrics'
matches, for identity timelines.

Ground-truth filtering: TrackEval's file-based MOTChallenge loader drops GT
rows with conf 0 or class != 1. 3D-POP's MOT files carry class -1, so that
loader would drop every row; here nothing is dropped unless the caller asks:
:func:`read_mot2d` with ``drop_ignored=True`` drops rows with conf 0 (the
MOTChallenge "ignore" flag) and never looks at the class column.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import motmetrics as mm
import numpy as np
from trackeval.metrics import CLEAR, HOTA, Identity

GATE_3D_M = 0.030
IOU_THRESHOLD = 0.5
# Similarity above this counts as a match in 3D: within the gate.
_SIMILARITY_EPS_3D = 1e-9
MOTMETRICS_FIELDS = (
    "mota",
    "motp",
    "idf1",
    "num_switches",
    "num_fragmentations",
    "mostly_tracked",
    "mostly_lost",
    "num_unique_objects",
    "recall",
    "precision",
    "num_false_positives",
    "num_misses",
    "num_frames",
)
_COUNT_FIELDS = frozenset(f for f in MOTMETRICS_FIELDS if f.startswith(("num_", "mostly_")))


@dataclass
class Tracks:
    """Rows of a MOT file as arrays.

    Attributes:
        frame: ``(R,)`` int64, 0-based frame index.
        id: ``(R,)`` int64 track (or GT) identity.
        data: ``(R, 4)`` box ``x, y, w, h`` (pixels) or ``(R, 3)`` position (metres).
        conf: ``(R,)`` confidence (1 for GT rows, NaN where the file has none).
    """

    frame: np.ndarray
    id: np.ndarray
    data: np.ndarray
    conf: np.ndarray

    def __post_init__(self) -> None:
        self.frame = np.asarray(self.frame, dtype=np.int64).ravel()
        n = self.frame.size
        self.id = np.asarray(self.id, dtype=np.int64).reshape(n)
        self.data = np.asarray(self.data, dtype=np.float64)
        if self.data.ndim != 2 or self.data.shape[0] != n:
            raise ValueError(f"data has shape {self.data.shape}; expected ({n}, 4) or ({n}, 3)")
        self.conf = (
            np.ones(n) if self.conf is None else np.asarray(self.conf, dtype=np.float64).reshape(n)
        )

    def __len__(self) -> int:
        return self.frame.size

    @property
    def dim(self) -> int:
        """4 for boxes, 3 for positions."""
        return self.data.shape[1]

    def select(self, mask: np.ndarray) -> Tracks:
        """The rows selected by ``mask``."""
        return Tracks(self.frame[mask], self.id[mask], self.data[mask], self.conf[mask])


def tracks_from_slots(
    values: np.ndarray, ids: np.ndarray, frames: np.ndarray | None = None
) -> Tracks:
    """Rows from per-frame slot arrays, as the pipeline and the 3D-POP reader give them.

    Args:
        values: ``(F, M, D)`` per-slot data (a box ``x, y, w, h`` or a position), NaN where absent.
        ids: ``(F, M)`` identity per slot (negative: none) or ``(M,)`` fixed per slot.
        frames: ``(F,)`` 0-based frame indices; ``arange(F)`` by default.

    A slot becomes a row when its identity is non-negative and its values are finite.
    """
    values = np.asarray(values, dtype=np.float64)
    F, M = values.shape[:2]
    ids = np.broadcast_to(np.asarray(ids, dtype=np.int64), (F, M))
    frames = np.arange(F) if frames is None else np.asarray(frames, dtype=np.int64)
    keep = (ids >= 0) & np.isfinite(values).all(axis=-1)
    f, m = np.nonzero(keep)
    return Tracks(frames[f], ids[f, m], values[f, m], None)


def boxes_xyxy_to_xywh(boxes: np.ndarray) -> np.ndarray:
    """``x1, y1, x2, y2`` to MOTChallenge ``x, y, w, h``."""
    b = np.asarray(boxes, dtype=np.float64)
    return np.concatenate([b[..., :2], b[..., 2:] - b[..., :2]], axis=-1)


def write_mot2d(path: str | Path, tracks: Tracks) -> None:
    """Write 2D rows as ``frame,id,x,y,w,h,conf,-1,-1,-1`` (1-based frames), sorted by frame, id."""
    if tracks.dim != 4:
        raise ValueError(f"2D MOT rows need boxes (x, y, w, h); got {tracks.dim} columns")
    order = np.lexsort((tracks.id, tracks.frame))
    conf = np.where(np.isfinite(tracks.conf), tracks.conf, 1.0)
    table = np.column_stack(
        [tracks.frame + 1, tracks.id, tracks.data, conf, -np.ones((len(tracks), 3))]
    )[order]
    np.savetxt(path, table, delimiter=",", fmt=["%d", "%d", *["%.3f"] * 4, "%.4f", *["%d"] * 3])


def write_mot3d(path: str | Path, tracks: Tracks) -> None:
    """Write 3D rows as ``frame,id,x,y,z`` (1-based frames, metres), sorted by frame, id."""
    if tracks.dim != 3:
        raise ValueError(f"3D MOT rows need positions (x, y, z); got {tracks.dim} columns")
    order = np.lexsort((tracks.id, tracks.frame))
    table = np.column_stack([tracks.frame + 1, tracks.id, tracks.data])[order]
    np.savetxt(path, table, delimiter=",", fmt=["%d", "%d", *["%.6f"] * 3])


def _read_table(path: str | Path, required: int, width: int) -> np.ndarray:
    """A MOT file as a ``(R, width)`` table; columns past ``required`` may be absent (NaN)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"MOT file {path} does not exist")
    rows = []
    for lineno, line in enumerate(path.read_text().splitlines(), start=1):
        if not line.strip():
            continue
        try:
            values = [float(v) for v in line.split(",")]
        except ValueError as exc:
            raise ValueError(
                f"{path}:{lineno}: not a comma-separated list of numbers: {line!r}"
            ) from exc
        if len(values) < required:
            raise ValueError(
                f"{path}:{lineno}: {len(values)} columns, a row needs at least {required}"
            )
        if values[0] < 1:
            raise ValueError(f"{path}:{lineno}: frame {values[0]:g} < 1; MOT frames are 1-based")
        rows.append((values + [np.nan] * width)[:width])
    return np.array(rows, dtype=np.float64).reshape(-1, width)


def read_mot2d(path: str | Path, drop_ignored: bool = False) -> Tracks:
    """Read a 2D MOT file (``frame,id,x,y,w,h[,conf,...]``).

    ``drop_ignored`` drops rows with conf 0, the MOTChallenge ground-truth
    "ignore" flag (see the module docstring).
    """
    t = _read_table(path, required=6, width=7)
    tracks = Tracks(t[:, 0] - 1, t[:, 1], t[:, 2:6], t[:, 6])
    return tracks.select(tracks.conf != 0) if drop_ignored else tracks


def read_mot3d(path: str | Path) -> Tracks:
    """Read a 3D MOT file (``frame,id,x,y,z``, metres)."""
    t = _read_table(path, required=5, width=5)
    return Tracks(t[:, 0] - 1, t[:, 1], t[:, 2:5], None)


def _per_frame(gt: Tracks, pred: Tracks) -> list[tuple[int, np.ndarray, np.ndarray]]:
    """(frame, GT row indices, prediction row indices) for every frame either has."""
    for name, t in (("ground truth", gt), ("prediction", pred)):
        if np.unique(np.column_stack([t.frame, t.id]), axis=0).shape[0] != len(t):
            raise ValueError(f"{name} has an identity twice in one frame; each (frame, id) once")
    frames = np.union1d(gt.frame, pred.frame)
    g_order = np.argsort(gt.frame, kind="stable")
    p_order = np.argsort(pred.frame, kind="stable")
    g_split = np.searchsorted(gt.frame[g_order], frames, side="left")
    g_end = np.searchsorted(gt.frame[g_order], frames, side="right")
    p_split = np.searchsorted(pred.frame[p_order], frames, side="left")
    p_end = np.searchsorted(pred.frame[p_order], frames, side="right")
    return [
        (int(f), g_order[a:b], p_order[c:d])
        for f, a, b, c, d in zip(frames, g_split, g_end, p_split, p_end, strict=True)
    ]


def _iou(gt_boxes: np.ndarray, pred_boxes: np.ndarray) -> np.ndarray:
    """IoU of ``x, y, w, h`` boxes, ``(G, P)``.

    Uses ``motmetrics.distances.boxiou``; its ``iou_matrix`` wrapper calls
    ``np.asfarray``, which NumPy 2 removed.
    """
    if len(gt_boxes) == 0 or len(pred_boxes) == 0:
        return np.zeros((len(gt_boxes), len(pred_boxes)))
    return mm.distances.boxiou(gt_boxes[:, None], pred_boxes[None, :])


def _iou_distance(gt_boxes: np.ndarray, pred_boxes: np.ndarray, max_distance: float) -> np.ndarray:
    """``1 - IoU``, NaN (no match allowed) beyond ``max_distance``, as ``iou_matrix``."""
    d = 1.0 - _iou(gt_boxes, pred_boxes)
    d[d > max_distance] = np.nan
    return d


def _motmetrics(frames, gt: Tracks, pred: Tracks, distance) -> tuple[dict, np.ndarray]:
    """motmetrics figures and the ``(M, 3)`` matches ``frame, gt_id, pred_id`` it made."""
    acc = mm.MOTAccumulator(auto_id=False)
    for f, gi, pi in frames:
        acc.update(gt.id[gi], pred.id[pi], distance(gt.data[gi], pred.data[pi]), frameid=f)
    summary = mm.metrics.create().compute(acc, metrics=list(MOTMETRICS_FIELDS), name="seq")
    row = summary.loc["seq"]
    figures = {k: int(row[k]) if k in _COUNT_FIELDS else float(row[k]) for k in MOTMETRICS_FIELDS}
    events = acc.mot_events
    matched = events[events["Type"].isin(["MATCH", "SWITCH"])]
    matches = np.column_stack(
        [
            matched.index.get_level_values("FrameId").to_numpy(dtype=np.int64),
            matched["OId"].to_numpy(dtype=np.int64),
            matched["HId"].to_numpy(dtype=np.int64),
        ]
    ).reshape(-1, 3)
    return figures, matches


def _trackeval_data(frames, gt: Tracks, pred: Tracks, similarity) -> dict:
    gt_ids, gt_idx = np.unique(gt.id, return_inverse=True)
    tr_ids, tr_idx = np.unique(pred.id, return_inverse=True)
    return {
        "num_timesteps": len(frames),
        "num_gt_ids": len(gt_ids),
        "num_tracker_ids": len(tr_ids),
        "num_gt_dets": len(gt),
        "num_tracker_dets": len(pred),
        "gt_ids": [gt_idx[gi] for _, gi, _ in frames],
        "tracker_ids": [tr_idx[pi] for _, _, pi in frames],
        "similarity_scores": [similarity(gt.data[gi], pred.data[pi]) for _, gi, pi in frames],
    }


def _trackeval(data: dict, threshold: float) -> dict:
    config = {"THRESHOLD": threshold, "PRINT_CONFIG": False}
    hota = HOTA().eval_sequence(data)
    clear = CLEAR(config).eval_sequence(data)
    ident = Identity(config).eval_sequence(data)
    return {
        "HOTA": float(np.mean(hota["HOTA"])),
        "DetA": float(np.mean(hota["DetA"])),
        "AssA": float(np.mean(hota["AssA"])),
        "LocA": float(np.mean(hota["LocA"])),
        "MOTA": float(clear["MOTA"]),
        "MOTP": float(clear["MOTP"]),
        "IDSW": int(clear["IDSW"]),
        "Frag": int(clear["Frag"]),
        "MT": int(clear["MT"]),
        "ML": int(clear["ML"]),
        "IDF1": float(ident["IDF1"]),
    }


def _combined(mmres: dict, teres: dict, gate: dict, matches: np.ndarray) -> dict:
    """The headline figures (paper names), both tools' full outputs and the matches."""
    return {
        "HOTA": teres["HOTA"],
        "DetA": teres["DetA"],
        "AssA": teres["AssA"],
        "MOTA": mmres["mota"],
        "MOTP": teres["MOTP"],
        "IDF1": mmres["idf1"],
        "IDS": mmres["num_switches"],
        "Frag": mmres["num_fragmentations"],
        "MT": mmres["mostly_tracked"],
        "ML": mmres["mostly_lost"],
        "num_gt_tracks": mmres["num_unique_objects"],
        "recall": mmres["recall"],
        "precision": mmres["precision"],
        "motp_distance": mmres["motp"],
        "gate": gate,
        "motmetrics": mmres,
        "trackeval": teres,
        "matches": matches,
    }


def evaluate_mot2d(gt: Tracks, pred: Tracks, iou_threshold: float = IOU_THRESHOLD) -> dict:
    """2D tracking metrics of one sequence-view (boxes ``x, y, w, h`` in pixels).

    ``motp_distance`` is motmetrics' mean ``1 - IoU`` of matches; ``MOTP`` is
    TrackEval's mean IoU (the paper's figure).
    """
    frames = _per_frame(gt, pred)
    mmres, matches = _motmetrics(
        frames, gt, pred, lambda g, p: _iou_distance(g, p, 1 - iou_threshold)
    )
    teres = _trackeval(_trackeval_data(frames, gt, pred, _iou), iou_threshold)
    return _combined(mmres, teres, {"iou": iou_threshold}, matches)


def evaluate_mot3d(gt: Tracks, pred: Tracks, gate: float = GATE_3D_M) -> dict:
    """3D tracking metrics of one sequence (positions in metres, usually the bottom keel).

    ``motp_distance`` is motmetrics' mean squared distance of matches (m^2);
    ``MOTP`` is TrackEval's mean similarity ``1 - d / gate``.
    """
    frames = _per_frame(gt, pred)
    mmres, matches = _motmetrics(
        frames, gt, pred, lambda g, p: mm.distances.norm2squared_matrix(g, p, max_d2=gate**2)
    )

    def similarity(g: np.ndarray, p: np.ndarray) -> np.ndarray:
        d = (
            np.sqrt(mm.distances.norm2squared_matrix(g, p))
            if len(g) and len(p)
            else np.zeros((len(g), len(p)))
        )
        return np.maximum(0.0, 1.0 - d / gate)

    teres = _trackeval(_trackeval_data(frames, gt, pred, similarity), _SIMILARITY_EPS_3D)
    return _combined(mmres, teres, {"distance_m": gate}, matches)
