"""Evaluation reports: ``metrics.json``, a markdown report beside the paper's figures, plots,
and the 3D tracks CSV.

:func:`evaluate` is the entry point for offline runs: it takes plain numpy
ground truth and predictions (as the pipeline and the 3D-POP reader give
them), computes pose accuracy (:mod:`.pose_metrics`) and tracking metrics
(:mod:`.mot`), and writes everything into one directory. Lengths are metres
in ``metrics.json`` and millimetres in the markdown report.
"""

from __future__ import annotations

import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
from scipy.optimize import linear_sum_assignment

from muppet3d_ros.core.keypoints import KEYPOINT_NAMES, PIGEON, Skeleton
from muppet3d_ros.eval.mot import (
    GATE_3D_M,
    boxes_xyxy_to_xywh,
    evaluate_mot2d,
    evaluate_mot3d,
    tracks_from_slots,
)
from muppet3d_ros.eval.pose_metrics import evaluate_poses

PAPER_SOURCE = "3D-MuPPET paper (Waldmann et al.): 3D pose error and 2D/3D tracking tables"
#: The paper's headline figures, under our metric names (fractions, metres).
PAPER_FIGURES: dict[str, dict[str, float]] = {
    "pose3d": {"rmse": 0.0240, "median": 0.0070, "pck05": 0.710, "pck10": 0.925},
    "track2d": {"HOTA": 0.86, "MOTA": 0.98, "MOTP": 0.90, "IDF1": 0.94, "IDS": 73},
    "track3d": {"MOTA": 0.85, "MT_ratio": 0.90, "ML": 0, "IDS": 8, "Frag": 1191},
}
PAPER_METHOD = {
    "pose3d": "3D-ViTPose*, 3D-POP test sequences",
    "track2d": "ViTPose* + SORT, 20 sequence-views, 10 birds",
    "track3d": "ViTPose*, 5 sequences, bottom keel, 30 mm gate",
}
TRACKS3D_HEADER = ("frame", "stamp_ns", "id", "keypoint", "x", "y", "z", "confidence", "views")


@dataclass
class View2D:
    """Ground truth and predictions of one camera, per frame and slot.

    Attributes:
        gt_keypoints: ``(F, N, K, 2)`` pixels; NaN where missing.
        gt_boxes: ``(F, N, 4)`` ``x1, y1, x2, y2``; NaN where the animal is absent.
        gt_ids: ``(N,)`` GT identity per slot.
        pred_keypoints: ``(F, M, K, 2)`` pixels.
        pred_boxes: ``(F, M, 4)`` ``x1, y1, x2, y2``.
        pred_track_ids: ``(F, M)`` track ID per slot, negative for none.
    """

    gt_keypoints: np.ndarray
    gt_boxes: np.ndarray
    gt_ids: np.ndarray
    pred_keypoints: np.ndarray
    pred_boxes: np.ndarray
    pred_track_ids: np.ndarray


def identity_map(matches: np.ndarray) -> dict[int, int]:
    """One-to-one map predicted ID -> GT ID maximising the frames matched together.

    ``matches`` rows are ``frame, gt_id, pred_id`` (from :mod:`.mot`); the
    assignment is the global one IDF1 uses, so a predicted ID that changed
    birds maps to the bird it followed longest and two IDs never share a bird.
    """
    if len(matches) == 0:
        return {}
    gts, gi = np.unique(matches[:, 1], return_inverse=True)
    preds, pi = np.unique(matches[:, 2], return_inverse=True)
    counts = np.zeros((len(preds), len(gts)), dtype=np.int64)
    np.add.at(counts, (pi, gi), 1)
    rows, cols = linear_sum_assignment(-counts)
    return {int(preds[r]): int(gts[c]) for r, c in zip(rows, cols, strict=True) if counts[r, c]}


def evaluate(
    out_dir: str | Path,
    *,
    gt3d: np.ndarray,
    gt_ids: np.ndarray,
    pred3d: np.ndarray,
    pred_ids: np.ndarray,
    frames: np.ndarray | None = None,
    views: Mapping[str, View2D] | None = None,
    match: str = "assignment",
    num_animals: int | None = None,
    gate: float = GATE_3D_M,
    meta: Mapping[str, Any] | None = None,
    skeleton: Skeleton = PIGEON,
) -> dict:
    """Compute every metric of one sequence and write the report into ``out_dir``.

    Args:
        gt3d: ``(F, N, K, 3)`` GT keypoints, metres; ``gt_ids`` ``(N,)`` their identities.
        pred3d: ``(F, M, K, 3)`` predicted keypoints, metres; ``pred_ids`` ``(F, M)``
            global IDs (negative: empty slot).
        frames: ``(F,)`` frame indices (default ``arange(F)``).
        views: optional 2D ground truth and predictions per camera.
        match: how predicted animals meet GT animals for pose accuracy:
            ``"assignment"`` (optimal per frame) or ``"identity"`` (each global ID
            is taken as the GT animal it was most often matched to in 3D tracking).
        num_animals: group label for the per-number-of-animals table (default: per frame).
        gate: 3D tracking gate (metres) on the skeleton's anchor keypoint (the
            pigeon's bottom keel, as the paper).
        meta: free-form facts recorded with the metrics (sequence, model, ...).
        skeleton: the keypoints' layout: their names and the tracked anchor.

    Returns:
        The metrics dict that was written to ``metrics.json`` (matches removed).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    F = gt3d.shape[0]
    frames = np.arange(F) if frames is None else np.asarray(frames, dtype=np.int64)
    gt_ids = np.asarray(gt_ids, dtype=np.int64)
    pred_ids = np.asarray(pred_ids, dtype=np.int64)

    anchor = skeleton.anchor
    track3d = evaluate_mot3d(
        tracks_from_slots(gt3d[:, :, anchor], gt_ids, frames),
        tracks_from_slots(pred3d[:, :, anchor], pred_ids, frames),
        gate=gate,
    )
    track3d["anchor"] = skeleton.keypoints[anchor]
    names = skeleton.keypoints
    matches3d = track3d.pop("matches")
    if match == "identity":
        to_gt = identity_map(matches3d)
        mapped = np.vectorize(lambda i: to_gt.get(int(i), -1), otypes=[np.int64])(pred_ids)
        pose3d, _ = evaluate_poses(
            gt3d,
            pred3d,
            match="identity",
            pred_ids=mapped,
            gt_ids=gt_ids,
            num_animals=num_animals,
            keypoint_names=names,
        )
    else:
        pose3d, _ = evaluate_poses(
            gt3d, pred3d, match=match, num_animals=num_animals, keypoint_names=names
        )

    metrics: dict[str, Any] = {
        "meta": {"frames": F, "gt_animals": int(gt_ids.size), "match": match, **(meta or {})},
        "pose3d": pose3d,
        "track3d": track3d,
        "paper": {"source": PAPER_SOURCE, "method": PAPER_METHOD, "figures": PAPER_FIGURES},
    }
    timelines = {"3d": matches3d}
    if views:
        metrics["pose2d"], metrics["track2d"] = {}, {}
        for cam, v in views.items():
            metrics["pose2d"][cam], _ = evaluate_poses(
                v.gt_keypoints,
                v.pred_keypoints,
                gt_boxes=v.gt_boxes,
                num_animals=num_animals,
                keypoint_names=names,
            )
            t2 = evaluate_mot2d(
                tracks_from_slots(boxes_xyxy_to_xywh(v.gt_boxes), v.gt_ids, frames),
                tracks_from_slots(boxes_xyxy_to_xywh(v.pred_boxes), v.pred_track_ids, frames),
            )
            timelines[cam] = t2.pop("matches")
            metrics["track2d"][cam] = t2
    write_metrics_json(out / "metrics.json", metrics)
    plot_error_per_keypoint(pose3d, out / "error_per_keypoint.png")
    for name, m in timelines.items():
        plot_identity_timeline(m, out / f"identity_timeline_{name}.png", title=name)
    (out / "report.md").write_text(markdown_report(metrics, sorted(timelines)))
    return metrics


def to_jsonable(obj: Any) -> Any:
    """Plain JSON types: numpy scalars and arrays converted, NaN and inf as null."""
    if isinstance(obj, Mapping):
        return {str(k): to_jsonable(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple, np.ndarray)):
        return [to_jsonable(v) for v in (obj.tolist() if isinstance(obj, np.ndarray) else obj)]
    if isinstance(obj, (np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, (float, np.floating)):
        return float(obj) if math.isfinite(obj) else None
    return obj


def write_metrics_json(path: str | Path, metrics: Mapping[str, Any]) -> None:
    """``metrics.json``: strict JSON (no NaN), keys sorted within the given top-level order."""
    Path(path).write_text(json.dumps(to_jsonable(metrics), indent=2, allow_nan=False) + "\n")


def write_tracks3d_csv(
    path: str | Path,
    frames: np.ndarray,
    stamps_ns: np.ndarray,
    ids: np.ndarray,
    keypoints: np.ndarray,
    confidence: np.ndarray,
    views: np.ndarray,
    keypoint_names: tuple[str, ...] = KEYPOINT_NAMES,
) -> None:
    """``tracks3d.csv``: one row per frame, animal and keypoint (metres, world frame).

    Args:
        frames, stamps_ns: ``(F,)`` frame index and source image stamp.
        ids: ``(F, M)`` global ID per slot; negative slots are skipped.
        keypoints: ``(F, M, K, 3)``; NaN stays ``nan`` in the file (missing, not zero).
        confidence, views: ``(F, M, K)`` per-keypoint confidence and supporting views.
    """
    ids = np.asarray(ids, dtype=np.int64)
    kp = np.asarray(keypoints, dtype=np.float64)
    K = kp.shape[2]
    f, m = np.nonzero(ids >= 0)
    rows = len(f) * K
    frame_col = np.repeat(np.asarray(frames, dtype=np.int64)[f], K)
    table = pd.DataFrame(
        {
            "frame": frame_col,
            "stamp_ns": np.repeat(np.asarray(stamps_ns, dtype=np.int64)[f], K),
            "id": np.repeat(ids[f, m], K),
            "keypoint": np.tile(np.asarray(keypoint_names, dtype=object), len(f)),
            "x": kp[f, m, :, 0].reshape(rows),
            "y": kp[f, m, :, 1].reshape(rows),
            "z": kp[f, m, :, 2].reshape(rows),
            "confidence": np.asarray(confidence, dtype=np.float64)[f, m].reshape(rows),
            "views": np.asarray(views, dtype=np.int64)[f, m].reshape(rows),
        },
        columns=list(TRACKS3D_HEADER),
    )
    table.to_csv(path, index=False, na_rep="nan", float_format="%.6f")


@dataclass
class Tracks3D:
    """A ``tracks3d.csv`` as slot arrays: ``frames`` ``(F,)``, ``stamps_ns`` ``(F,)``,
    ``ids`` ``(F, M)`` (-1: empty), ``keypoints`` ``(F, M, K, 3)``, ``confidence`` and
    ``views`` ``(F, M, K)``."""

    frames: np.ndarray
    stamps_ns: np.ndarray
    ids: np.ndarray
    keypoints: np.ndarray
    confidence: np.ndarray
    views: np.ndarray


def read_tracks3d_csv(
    path: str | Path, keypoint_names: tuple[str, ...] = KEYPOINT_NAMES
) -> Tracks3D:
    """Read a file written by :func:`write_tracks3d_csv` back into slot arrays.

    Slots are the file's IDs in ascending order; a keypoint the file does not
    list for an animal and frame is NaN.
    """
    path = Path(path)
    table = pd.read_csv(path)
    missing = [c for c in TRACKS3D_HEADER if c not in table.columns]
    if missing:
        raise ValueError(f"{path}: columns {missing} missing; expected {list(TRACKS3D_HEADER)}")
    unknown = sorted(set(table["keypoint"]) - set(keypoint_names))
    if unknown:
        raise ValueError(f"{path}: unknown keypoints {unknown}; expected {list(keypoint_names)}")
    frames, fi = np.unique(table["frame"].to_numpy(dtype=np.int64), return_inverse=True)
    ids, mi = np.unique(table["id"].to_numpy(dtype=np.int64), return_inverse=True)
    ki = table["keypoint"].map({n: k for k, n in enumerate(keypoint_names)}).to_numpy()
    F, M, K = len(frames), len(ids), len(keypoint_names)
    kp = np.full((F, M, K, 3), np.nan)
    kp[fi, mi, ki] = table[["x", "y", "z"]].to_numpy(dtype=np.float64)
    conf = np.zeros((F, M, K))
    conf[fi, mi, ki] = table["confidence"].to_numpy(dtype=np.float64)
    views = np.zeros((F, M, K), dtype=np.int64)
    views[fi, mi, ki] = table["views"].to_numpy(dtype=np.int64)
    present = np.zeros((F, M), dtype=bool)
    present[fi, mi] = True
    stamps = np.zeros(F, dtype=np.int64)
    stamps[fi] = table["stamp_ns"].to_numpy(dtype=np.int64)
    return Tracks3D(frames, stamps, np.where(present, ids[None], -1), kp, conf, views)


def tracks3d_from_outputs(outputs: Sequence[Any], frames: np.ndarray | None = None) -> Tracks3D:
    """Slot arrays from the fusion's outputs (``FusionOutput``: ``stamp_ns, ids, keypoints,
    confidence, num_views``), one frame per output; slots are the IDs in ascending order.

    ``frames`` gives each output's frame index (default ``arange(len(outputs))``).
    """
    F = len(outputs)
    all_ids = np.unique(np.concatenate([np.asarray(o.ids, dtype=np.int64) for o in outputs]))
    K = np.asarray(outputs[0].keypoints).shape[1]
    M = len(all_ids)
    kp = np.full((F, M, K, 3), np.nan)
    conf = np.zeros((F, M, K))
    views = np.zeros((F, M, K), dtype=np.int64)
    ids = np.full((F, M), -1, dtype=np.int64)
    for f, o in enumerate(outputs):
        m = np.searchsorted(all_ids, np.asarray(o.ids, dtype=np.int64))
        ids[f, m] = all_ids[m]
        kp[f, m] = o.keypoints
        conf[f, m] = o.confidence
        views[f, m] = o.num_views
    stamps = np.array([o.stamp_ns for o in outputs], dtype=np.int64)
    frames = np.arange(F) if frames is None else np.asarray(frames, dtype=np.int64)
    return Tracks3D(frames, stamps, ids, kp, conf, views)


def plot_error_per_keypoint(summary: Mapping[str, Any], path: str | Path) -> None:
    """Bar chart of RMSE and median error per keypoint (millimetres)."""
    names = list(summary["per_keypoint"])
    rmse = [1000 * _nan(summary["per_keypoint"][n]["rmse"]) for n in names]
    median = [1000 * _nan(summary["per_keypoint"][n]["median"]) for n in names]
    x = np.arange(len(names))
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.bar(x - 0.2, rmse, 0.4, label="RMSE")
    ax.bar(x + 0.2, median, 0.4, label="median")
    ax.set_xticks(x, names, rotation=45, ha="right")
    ax.set_ylabel("error (mm)")
    ax.set_title("3D keypoint error")
    ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def plot_identity_timeline(matches: np.ndarray, path: str | Path, title: str = "") -> None:
    """GT identity (rows) over frames, coloured by the predicted ID matched to it."""
    fig, ax = plt.subplots(figsize=(9, 3.5))
    if len(matches):
        gt_rows = {g: r for r, g in enumerate(np.unique(matches[:, 1]))}
        y = np.array([gt_rows[g] for g in matches[:, 1]])
        preds = np.unique(matches[:, 2])
        colour = np.searchsorted(preds, matches[:, 2])
        sc = ax.scatter(
            matches[:, 0],
            y,
            c=colour,
            cmap="tab20",
            s=6,
            marker="s",
            vmin=0,
            vmax=max(len(preds) - 1, 1),
        )
        ax.set_yticks(range(len(gt_rows)), [str(g) for g in gt_rows])
        for r, g in enumerate(gt_rows):
            sel = matches[:, 1] == g
            for p in np.unique(matches[sel, 2]):
                first = matches[sel][matches[sel, 2] == p][0, 0]
                ax.annotate(
                    str(p),
                    (first, r),
                    textcoords="offset points",
                    xytext=(0, 5),
                    fontsize=7,
                    color=sc.cmap(sc.norm(np.searchsorted(preds, p))),
                )
    ax.set_xlabel("frame")
    ax.set_ylabel("GT identity")
    ax.set_title(f"identity timeline {title}: predicted ID per GT animal")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _nan(v: float | None) -> float:
    return float("nan") if v is None else float(v)


def _fmt(v: Any, kind: str) -> str:
    if v is None or (isinstance(v, float) and not math.isfinite(v)):
        return "n/a"
    if kind == "mm":
        return f"{1000 * v:.1f}"
    if kind == "pct":
        return f"{100 * v:.1f}"
    if kind == "ratio":
        return f"{v:.2f}"
    return f"{int(v)}"


def _table(header: list[str], rows: list[list[str]]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(r) + " |" for r in rows]
    return "\n".join(lines)


def markdown_report(metrics: Mapping[str, Any], timelines: list[str]) -> str:
    """The report text: our figures beside the paper's, then the details."""
    paper = PAPER_FIGURES
    p3 = metrics["pose3d"]["overall"]
    t3 = metrics["track3d"]
    mt_ratio = t3["MT"] / t3["num_gt_tracks"] if t3["num_gt_tracks"] else None
    meta = metrics["meta"]
    parts = [
        "# Evaluation report",
        "",
        *([f"**{meta['scored_window']}**", ""] if meta.get("scored_window") else []),
        "Facts: " + ", ".join(f"{k} = {v}" for k, v in meta.items()),
        "",
        f"Paper figures: {PAPER_SOURCE}.",
        "",
        "## 3D pose accuracy",
        "",
        _table(
            ["metric", "ours", f"paper ({PAPER_METHOD['pose3d']})"],
            [
                ["RMSE (mm)", _fmt(p3["rmse"], "mm"), _fmt(paper["pose3d"]["rmse"], "mm")],
                ["median (mm)", _fmt(p3["median"], "mm"), _fmt(paper["pose3d"]["median"], "mm")],
                ["PCK05 (%)", _fmt(p3["pck05"], "pct"), _fmt(paper["pose3d"]["pck05"], "pct")],
                ["PCK10 (%)", _fmt(p3["pck10"], "pct"), _fmt(paper["pose3d"]["pck10"], "pct")],
            ],
        ),
        "",
        f"{p3['count']} GT keypoints scored, {p3['missed']} without a prediction "
        "(counted as wrong for PCK, left out of RMSE and median).",
        "",
        "![error per keypoint](error_per_keypoint.png)",
        "",
        "### Per keypoint",
        "",
        _pose_rows(metrics["pose3d"]["per_keypoint"], "keypoint"),
        "",
        "### Per number of animals",
        "",
        _pose_rows(metrics["pose3d"]["per_num_animals"], "animals"),
        "",
        f"## 3D tracking ({t3['anchor']}, {1000 * t3['gate']['distance_m']:.0f} mm gate)",
        "",
        _table(
            ["metric", "ours", f"paper ({PAPER_METHOD['track3d']})"],
            [
                ["MOTA", _fmt(t3["MOTA"], "ratio"), _fmt(paper["track3d"]["MOTA"], "ratio")],
                [
                    "MT (share)",
                    _fmt(mt_ratio, "ratio"),
                    _fmt(paper["track3d"]["MT_ratio"], "ratio"),
                ],
                ["ML", _fmt(t3["ML"], "int"), _fmt(paper["track3d"]["ML"], "int")],
                ["IDS", _fmt(t3["IDS"], "int"), _fmt(paper["track3d"]["IDS"], "int")],
                ["Frag", _fmt(t3["Frag"], "int"), _fmt(paper["track3d"]["Frag"], "int")],
                ["IDF1", _fmt(t3["IDF1"], "ratio"), "n/a"],
                ["HOTA", _fmt(t3["HOTA"], "ratio"), "n/a"],
            ],
        ),
    ]
    if "track2d" in metrics:
        rows = []
        for cam, t in metrics["track2d"].items():
            pose = metrics["pose2d"][cam]["overall"]
            rows.append(
                [
                    cam,
                    *(_fmt(t[k], "ratio") for k in ("HOTA", "MOTA", "MOTP", "IDF1")),
                    _fmt(t["IDS"], "int"),
                    f"{pose['median']:.1f}",
                    _fmt(pose["pck10"], "pct"),
                ]
            )
        p2 = paper["track2d"]
        rows.append(
            [
                "paper (combined)",
                *(_fmt(p2[k], "ratio") for k in ("HOTA", "MOTA", "MOTP", "IDF1")),
                _fmt(p2["IDS"], "int"),
                "n/a",
                "n/a",
            ]
        )
        parts += [
            "",
            "## 2D tracking per camera (IoU 0.5) and 2D pose",
            "",
            _table(
                ["view", "HOTA", "MOTA", "MOTP", "IDF1", "IDS", "median (px)", "PCK10 (%)"], rows
            ),
            "",
            f"Paper: {PAPER_METHOD['track2d']}; its IDS is the sum over 20 sequence-views.",
        ]
    parts += ["", "## Identity timelines", ""]
    parts += [f"![identity timeline {n}](identity_timeline_{n}.png)" for n in timelines]
    parts += [
        "",
        "MOTA, IDF1, IDS, Frag, MT, ML from py-motmetrics; HOTA, DetA, AssA and MOTP from "
        "TrackEval (run in-process on the same matches' similarities).",
        "",
    ]
    return "\n".join(parts)


def _pose_rows(groups: Mapping[Any, Mapping[str, Any]], label: str) -> str:
    rows = [
        [
            str(name),
            str(g["count"]),
            str(g["missed"]),
            _fmt(g["rmse"], "mm"),
            _fmt(g["median"], "mm"),
            _fmt(g["pck05"], "pct"),
            _fmt(g["pck10"], "pct"),
        ]
        for name, g in groups.items()
    ]
    return _table(
        [label, "GT", "missed", "RMSE (mm)", "median (mm)", "PCK05 (%)", "PCK10 (%)"], rows
    )
