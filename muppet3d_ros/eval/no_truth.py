"""What a run on a plain recording (no ground truth) can tell: identities, tracks, views, errors.

A lab's own bag has images (or detections) and a calibration but no
``/ground_truth/poses``; accuracy and tracking scores (PCK, RMSE, MOTA, IDF1,
HOTA) need that truth and are left out, saying so. What remains is measured
from the pipeline's own output: how many identities it made and how long they
lived, how many views support each triangulated keypoint, and how far the
fused points reproject from the 2D keypoints they came from.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from ..core.fusion import STATE_CONFIRMED, FusionOutput
from ..core.keypoints import KEYPOINT_NAMES
from .pipeline import PipelineResult

LEFT_OUT = (
    "no ground truth in the input (/ground_truth/poses): PCK, RMSE, median error, "
    "MOTA, IDF1, IDS, HOTA and the 2D pose scores are not computed"
)


def _quantiles(values: np.ndarray) -> dict[str, float | None]:
    values = values[np.isfinite(values)]
    if values.size == 0:
        return {"n": 0, "median": None, "p90": None, "p99": None, "max": None}
    q = np.percentile(values, [50, 90, 99])
    return {
        "n": int(values.size),
        "median": float(q[0]),
        "p90": float(q[1]),
        "p99": float(q[2]),
        "max": float(values.max()),
    }


def _identities(outputs: list[FusionOutput]) -> dict[str, Any]:
    first: dict[int, int] = {}
    last: dict[int, int] = {}
    present: dict[int, int] = {}
    confirmed: dict[int, int] = {}
    for k, out in enumerate(outputs):
        for ident, state in zip(out.ids.tolist(), out.state.tolist(), strict=True):
            first.setdefault(ident, k)
            last[ident] = k
            present[ident] = present.get(ident, 0) + 1
            confirmed[ident] = confirmed.get(ident, 0) + int(state == STATE_CONFIRMED)
    stamps = np.array([o.stamp_ns for o in outputs], dtype=np.int64)
    per_id = {
        str(i): {
            "first_s": float((stamps[first[i]] - stamps[0]) * 1e-9),
            "length_s": float((stamps[last[i]] - stamps[first[i]]) * 1e-9),
            "frame_sets": present[i],
            "confirmed_frame_sets": confirmed[i],
        }
        for i in sorted(first)
    }
    lengths = np.array([v["frame_sets"] for v in per_id.values()], dtype=float)
    return {
        "count": len(per_id),
        "animals_per_frame_set": _quantiles(np.array([len(o.ids) for o in outputs], float)),
        "frame_sets_per_identity": _quantiles(lengths),
        "table_events": sum(len(o.events) for o in outputs),
        "per_identity": per_id,
    }


def _views(outputs: list[FusionOutput]) -> dict[str, Any]:
    views = np.concatenate([o.num_views.reshape(-1, len(KEYPOINT_NAMES)) for o in outputs])
    triangulated = views > 0
    counts = np.bincount(views[triangulated].astype(int)) if triangulated.any() else []
    per_keypoint = {
        name: {
            "triangulated_share": float(triangulated[:, k].mean()) if len(views) else 0.0,
            "mean_views": float(views[triangulated[:, k], k].mean())
            if triangulated[:, k].any()
            else None,
        }
        for k, name in enumerate(KEYPOINT_NAMES)
    }
    return {
        "histogram": {str(n): int(c) for n, c in enumerate(counts) if c},
        "per_keypoint": per_keypoint,
    }


def _tracks2d(result: PipelineResult) -> dict[str, Any]:
    out = {}
    for cam, dets in result.tracks.items():
        ids = np.concatenate([d.track_ids for d in dets]) if dets else np.zeros(0, int)
        ids = ids[ids >= 0]
        lengths = np.unique(ids, return_counts=True)[1].astype(float)
        out[cam] = {
            "images": len(dets),
            "detections_per_image": _quantiles(np.array([len(d.boxes) for d in dets], float)),
            "tracks": len(lengths),
            "frames_per_track": _quantiles(lengths),
        }
    return out


def summarize(result: PipelineResult) -> dict[str, Any]:
    """The ground-truth-free figures of one run, as JSON-ready values."""
    outputs = result.outputs
    if not outputs:
        raise ValueError("the pipeline fused no frame set; nothing to report")
    stamps = [o.stamp_ns for o in outputs]
    reproj = np.concatenate([o.reproj_error for o in outputs])
    return {
        "scores": LEFT_OUT,
        "frame_sets": len(outputs),
        "duration_s": float((stamps[-1] - stamps[0]) * 1e-9),
        "identities": _identities(outputs),
        "views_per_keypoint": _views(outputs),
        "reprojection_error_px": _quantiles(reproj),
        "tracks2d": _tracks2d(result),
        "pipeline_counters": result.counters,
        "interrupted": result.interrupted,
    }


def _fmt(value: float | None, unit: str = "") -> str:
    return "-" if value is None else f"{value:.2f}{unit}"


def write_report(out: Path, summary: dict[str, Any], meta: dict[str, Any]) -> None:
    """``metrics.json`` and ``report.md`` of :func:`summarize`'s figures."""
    out.mkdir(parents=True, exist_ok=True)
    (out / "metrics.json").write_text(json.dumps({**summary, "meta": meta}, indent=2))
    ids, reproj = summary["identities"], summary["reprojection_error_px"]
    lines = [
        f"# muppet3d eval (no ground truth): {meta.get('input', '')}",
        "",
        f"**Scores left out**: {summary['scores']}.",
        "",
        f"- frame sets fused: {summary['frame_sets']} over {summary['duration_s']:.1f} s",
        f"- identities: {ids['count']} ({ids['table_events']} identity-table events); "
        f"animals per frame set median {_fmt(ids['animals_per_frame_set']['median'])}",
        f"- frame sets per identity: median {_fmt(ids['frame_sets_per_identity']['median'])}, "
        f"max {_fmt(ids['frame_sets_per_identity']['max'])}",
        f"- reprojection error per animal: median {_fmt(reproj['median'], ' px')}, "
        f"p90 {_fmt(reproj['p90'], ' px')}, p99 {_fmt(reproj['p99'], ' px')}",
        "",
        "## Identities",
        "",
        "| id | first (s) | length (s) | frame sets | confirmed |",
        "|---|---|---|---|---|",
        *(
            f"| {i} | {v['first_s']:.2f} | {v['length_s']:.2f} | {v['frame_sets']} | "
            f"{v['confirmed_frame_sets']} |"
            for i, v in ids["per_identity"].items()
        ),
        "",
        "## Views per triangulated keypoint",
        "",
        "| keypoint | triangulated | mean views |",
        "|---|---|---|",
        *(
            f"| {name} | {100 * v['triangulated_share']:.1f} % | {_fmt(v['mean_views'])} |"
            for name, v in summary["views_per_keypoint"]["per_keypoint"].items()
        ),
        "",
        f"Views histogram (views: keypoints): {summary['views_per_keypoint']['histogram']}",
        "",
        "## 2D tracks per camera",
        "",
        "| camera | images | detections per image (median) | tracks | frames per track (median) |",
        "|---|---|---|---|---|",
        *(
            f"| {cam} | {v['images']} | {_fmt(v['detections_per_image']['median'])} | "
            f"{v['tracks']} | {_fmt(v['frames_per_track']['median'])} |"
            for cam, v in summary["tracks2d"].items()
        ),
        "",
    ]
    (out / "report.md").write_text("\n".join(lines))


# A camera's 2D tracks are numbered by the fused frame set nearest in stamp, when
# closer than half a frame at 30 Hz (the views of one frame set differ by the sync slop).
FRAME_MATCH_NS = 16_000_000


def frame_numbers(stamps_ns: np.ndarray) -> Any:
    """``frame_of(stamps)``: index of the nearest of sorted ``stamps_ns``, -1 when none is near."""
    ref = np.asarray(stamps_ns, dtype=np.int64)

    def frame_of(stamps: np.ndarray) -> np.ndarray:
        stamps = np.asarray(stamps, dtype=np.int64)
        at = np.searchsorted(ref, stamps)
        lo, hi = np.clip(at - 1, 0, len(ref) - 1), np.clip(at, 0, len(ref) - 1)
        pick = np.where(np.abs(ref[lo] - stamps) <= np.abs(ref[hi] - stamps), lo, hi)
        return np.where(np.abs(ref[pick] - stamps) <= FRAME_MATCH_NS, pick, -1).astype(np.int64)

    return frame_of


def describe_bag(
    bag: Path, out: Path, source: str, config: Any = None, estimator: Any = None
) -> dict[str, Any]:
    """Run the pipeline over a bag without ground truth; write its outputs and what they tell."""
    from .offline import run_bag_printing_progress, write_outputs
    from .report import tracks3d_from_outputs

    result = run_bag_printing_progress(bag, source, config, estimator)
    summary = summarize(result)
    tracks = tracks3d_from_outputs(result.outputs)
    write_outputs(out, result, tracks, frame_numbers(tracks.stamps_ns))
    write_report(out, summary, {"input": str(bag), "source": source})
    return summary
