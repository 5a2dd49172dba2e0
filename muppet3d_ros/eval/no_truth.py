"""What a run on a plain recording (no ground truth) can tell: identities, views, errors, bones.

A lab's own bag has images (or detections) and a calibration but no
``/ground_truth/poses``; accuracy and tracking scores (PCK, RMSE, MOTA, IDF1,
HOTA) need that truth and are left out, saying so. What remains is measured
from the pipeline's own output:

- how many identities it made and over how many frame sets each lived;
- how many views support each triangulated keypoint;
- how far the fused points reproject from the 2D keypoints they came from,
  per animal and per camera (each camera against the track bound to the
  identity in that frame set);
- how much each skeleton edge's length varies over the run (median and
  interquartile range: a rigid bone that changes length is a bad keypoint or
  a bad calibration);
- the fusion's own check of each camera against the others (a camera
  consistently off, as a wrong extrinsic makes it), where the fusion reports one;
- with a reference (another tool's triangulation of the same recording,
  :mod:`.reference3d`), how far our 3D lies from it.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from ..core.camera import Rig
from ..core.fusion import STATE_CONFIRMED, FusionOutput
from ..core.keypoints import PIGEON, Skeleton
from ..offline.pipeline import PipelineResult
from .pose_metrics import align_by_assignment, pose_errors, scale_3d
from .reference3d import Reference3D
from .report import write_metrics_json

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


def _views(outputs: list[FusionOutput], names: Sequence[str]) -> dict[str, Any]:
    views = np.concatenate([o.num_views.reshape(-1, len(names)) for o in outputs])
    triangulated = views > 0
    counts = np.bincount(views[triangulated].astype(int)) if triangulated.any() else []
    per_keypoint = {
        name: {
            "triangulated_share": float(triangulated[:, k].mean()) if len(views) else 0.0,
            "mean_views": float(views[triangulated[:, k], k].mean())
            if triangulated[:, k].any()
            else None,
        }
        for k, name in enumerate(names)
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


def camera_reprojection(result: PipelineResult, rig: Rig) -> dict[str, Any]:
    """Per camera: distances (px) from the fused keypoints, projected, to that camera's 2D ones.

    For every identity of every frame set, the camera's track bound to it (the
    identity table) in the camera's message nearest the frame set's stamp;
    only keypoints triangulated in that frame set and seen by the camera count.
    """
    errors: dict[str, list[np.ndarray]] = {cam: [] for cam in result.tracks}
    nearest = {}
    for cam, dets in result.tracks.items():
        stamps = np.array([d.stamp_ns for d in dets], dtype=np.int64)
        order = np.argsort(stamps, kind="stable")
        nearest[cam] = (order, frame_numbers(stamps[order]))
    for out in result.outputs:
        triangulated = out.num_views > 0
        for cam, dets in result.tracks.items():
            if cam not in rig.names or not dets:
                continue
            order, frame_of = nearest[cam]
            at = int(frame_of(np.array([out.stamp_ns]))[0])
            if at < 0:
                continue
            det = dets[order[at]]
            for m, ident in enumerate(out.ids.tolist()):
                track = out.table.get(ident, {}).get("tracks", {}).get(cam)
                hit = np.flatnonzero(det.track_ids == track) if track is not None else []
                if not len(hit):
                    continue
                seen = det.keypoints[hit[0]]
                use = triangulated[m] & (seen[:, 2] > 0) & np.isfinite(seen[:, :2]).all(axis=1)
                if use.any():
                    uv = rig[cam].project(out.keypoints[m][use])
                    errors[cam].append(np.linalg.norm(uv - seen[use, :2], axis=1))
    return {cam: _quantiles(np.concatenate(e) if e else np.zeros(0)) for cam, e in errors.items()}


def bone_lengths(outputs: Sequence[FusionOutput], skeleton: Skeleton) -> dict[str, Any]:
    """Per skeleton edge: its length (m) over the run, median and interquartile range.

    Only frame sets in which both ends were triangulated count (not the
    filter's predictions). ``relative_iqr`` is the IQR over the median.
    """
    edges = np.asarray(skeleton.edges, dtype=np.intp).reshape(-1, 2)
    lengths: list[np.ndarray] = []
    for out in outputs:
        kp = np.asarray(out.keypoints, dtype=np.float64)
        both = (out.num_views[:, edges] > 0).all(axis=2)  # (M, E)
        length = np.linalg.norm(kp[:, edges[:, 0]] - kp[:, edges[:, 1]], axis=-1)
        lengths.append(np.where(both, length, np.nan))
    table = np.concatenate(lengths) if lengths else np.zeros((0, len(edges)))
    names = skeleton.keypoints
    out: dict[str, Any] = {}
    for e, (a, b) in enumerate(edges.tolist()):
        values = table[:, e][np.isfinite(table[:, e])]
        key = f"{names[a]}-{names[b]}"
        if not values.size:
            out[key] = {"n": 0, "median_m": None, "iqr_m": None, "relative_iqr": None}
            continue
        q25, q50, q75 = np.percentile(values, [25, 50, 75])
        out[key] = {
            "n": int(values.size),
            "median_m": float(q50),
            "iqr_m": float(q75 - q25),
            "relative_iqr": float((q75 - q25) / q50) if q50 > 0 else None,
        }
    return out


def camera_consistency(outputs: Sequence[FusionOutput]) -> dict[str, Any] | None:
    """The fusion's per-camera check, as its last frame set left it; None before it had one.

    ``cameras``: ``{camera: {error_px, frames, flagged, reason, ...}}`` (the
    fusion's ``camera_health``); ``flagged_frame_sets``: in how many frame sets
    each camera was flagged.
    """
    health = [o.camera_health for o in outputs if o.camera_health]
    if not health:
        return None
    flagged = {cam: sum(bool(h.get(cam, {}).get("flagged")) for h in health) for cam in health[-1]}
    return {"cameras": health[-1], "flagged_frame_sets": flagged, "frame_sets": len(health)}


def capture_numbers(result: PipelineResult) -> Callable[[np.ndarray], np.ndarray]:
    """``frame_of(stamps)``: the capture number of each stamp, its place among the captures.

    The recording's captures are the messages of the camera that has the most,
    in stamp order (a video's frames, as an importer writes them); a stamp near
    none of them is -1.
    """
    cam = max(result.tracks, key=lambda c: len(result.tracks[c]))
    return frame_numbers(np.sort(np.array([d.stamp_ns for d in result.tracks[cam]], np.int64)))


def against_reference(
    result: PipelineResult, reference: Reference3D, skeleton: Skeleton
) -> dict[str, Any]:
    """Distances (m) of our triangulated keypoints to the reference's, per keypoint and overall.

    A frame set meets the reference frame of its capture number
    (:func:`capture_numbers`); per frame, our animals meet the reference's tracks
    by optimal assignment on mean keypoint distance. Only keypoints triangulated
    in the frame set count; ``missed`` are reference keypoints without one of ours.
    """
    ref = reference.points
    F, K = ref.shape[0], skeleton.num_keypoints
    frames = capture_numbers(result)(np.array([o.stamp_ns for o in result.outputs], np.int64))
    width = max((len(o.ids) for o in result.outputs), default=0)
    ours = np.full((F, width, K, 3), np.nan)
    for f, out in zip(frames.tolist(), result.outputs, strict=True):
        if 0 <= f < F and len(out.ids):
            kp = np.where((out.num_views > 0)[..., None], out.keypoints, np.nan)
            ours[f, : len(out.ids)] = kp
    aligned = align_by_assignment(ref, ours)
    errors = pose_errors(ref, aligned, scale_3d(ref))
    per_keypoint = {}
    for k, name in enumerate(skeleton.keypoints):
        sel = errors.error[errors.keypoint == k]
        per_keypoint[name] = {**_quantiles(sel), "missed": int(np.isnan(sel).sum())}
    on = frames[(frames >= 0) & (frames < F)]
    return {
        "source": reference.source,
        "unit_scale": reference.unit_scale,
        "reference_frames": F,
        "frame_sets_on_reference": len(on),
        "overall_m": {**_quantiles(errors.error), "missed": int(np.isnan(errors.error).sum())},
        "per_keypoint_m": per_keypoint,
    }


def summarize(
    result: PipelineResult,
    rig: Rig,
    skeleton: Skeleton = PIGEON,
    reference: Reference3D | None = None,
) -> dict[str, Any]:
    """The ground-truth-free figures of one run, as JSON-ready values."""
    outputs = result.outputs
    if not outputs:
        raise ValueError("the pipeline fused no frame set; nothing to report")
    stamps = [o.stamp_ns for o in outputs]
    reproj = np.concatenate([o.reproj_error for o in outputs])
    summary = {
        "scores": LEFT_OUT,
        "skeleton": skeleton.name,
        "frame_sets": len(outputs),
        "duration_s": float((stamps[-1] - stamps[0]) * 1e-9),
        "world": outputs[-1].world.describe(),
        "identities": _identities(outputs),
        "views_per_keypoint": _views(outputs, skeleton.keypoints),
        "reprojection_error_px": _quantiles(reproj),
        "reprojection_error_px_per_camera": camera_reprojection(result, rig),
        "bone_length": bone_lengths(outputs, skeleton),
        "camera_consistency": camera_consistency(outputs),
        "tracks2d": _tracks2d(result),
        "pipeline_counters": result.counters,
        "interrupted": result.interrupted,
    }
    if reference is not None:
        summary["reference"] = against_reference(result, reference, skeleton)
    return summary


def _fmt(value: float | None, unit: str = "", scale: float = 1.0) -> str:
    return "-" if value is None else f"{scale * value:.2f}{unit}"


def _consistency_lines(consistency: Mapping[str, Any] | None) -> list[str]:
    if consistency is None:
        return ["The fusion reported no per-camera check for this run.", ""]
    lines = [
        "| camera | error (px) | frame sets | flagged | flagged in frame sets | reason |",
        "|---|---|---|---|---|---|",
    ]
    for cam, h in consistency["cameras"].items():
        error = h.get("error_px")
        lines.append(
            f"| {cam} | {_fmt(error if error is None or np.isfinite(error) else None)} | "
            f"{h.get('frames', '-')} | {'**yes**' if h.get('flagged') else 'no'} | "
            f"{consistency['flagged_frame_sets'].get(cam, 0)} of {consistency['frame_sets']} | "
            f"{h.get('reason', '')} |"
        )
    flagged = [c for c, h in consistency["cameras"].items() if h.get("flagged")]
    verdict = (
        f"**Flagged: {', '.join(flagged)}**: its views do not meet the others' rays; check "
        "its calibration (`muppet3d check-calibration`) before trusting its data."
        if flagged
        else "No camera is flagged."
    )
    return [*lines, "", verdict, ""]


def _reference_lines(ref: Mapping[str, Any] | None) -> list[str]:
    if ref is None:
        return []
    o = ref["overall_m"]
    return [
        "## Against the reference 3D",
        "",
        f"Reference `{ref['source']}` ({ref['reference_frames']} frames, "
        f"{ref['unit_scale']:g} m per unit); {ref['frame_sets_on_reference']} of our frame sets "
        "lie on its frames. Not ground truth: another triangulation of the same recording.",
        "",
        f"- distance: median {_fmt(o['median'], ' mm', 1000)}, p90 {_fmt(o['p90'], ' mm', 1000)} "
        f"over {o['n']} keypoints; {o['missed']} reference keypoints without one of ours",
        "",
        "| keypoint | n | median (mm) | p90 (mm) | missed |",
        "|---|---|---|---|---|",
        *(
            f"| {name} | {v['n']} | {_fmt(v['median'], '', 1000)} | {_fmt(v['p90'], '', 1000)} | "
            f"{v['missed']} |"
            for name, v in ref["per_keypoint_m"].items()
        ),
        "",
    ]


def write_report(out: Path, summary: dict[str, Any], meta: dict[str, Any]) -> None:
    """``metrics.json`` and ``report.md`` of :func:`summarize`'s figures."""
    out.mkdir(parents=True, exist_ok=True)
    write_metrics_json(out / "metrics.json", {**summary, "meta": meta})
    ids, reproj = summary["identities"], summary["reprojection_error_px"]
    lines = [
        f"# muppet3d eval (no ground truth): {meta.get('input', '')}",
        "",
        f"**Scores left out**: {summary['scores']}.",
        "",
        f"- skeleton: {summary['skeleton']}; world frame: {summary['world']}",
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
        "## Reprojection error per camera",
        "",
        "Fused keypoints projected into each camera, against the 2D keypoints of the "
        "camera's track bound to the identity.",
        "",
        "| camera | keypoints | median (px) | p90 (px) |",
        "|---|---|---|---|",
        *(
            f"| {cam} | {v['n']} | {_fmt(v['median'])} | {_fmt(v['p90'])} |"
            for cam, v in summary["reprojection_error_px_per_camera"].items()
        ),
        "",
        "## Camera consistency",
        "",
        *_consistency_lines(summary["camera_consistency"]),
        "## Bone lengths over the run",
        "",
        "Per skeleton edge, where both ends were triangulated: a stable edge has a small "
        "interquartile range (IQR).",
        "",
        "| edge | n | median (mm) | IQR (mm) | IQR / median |",
        "|---|---|---|---|---|",
        *(
            f"| {edge} | {v['n']} | {_fmt(v['median_m'], '', 1000)} | "
            f"{_fmt(v['iqr_m'], '', 1000)} | {_fmt(v['relative_iqr'])} |"
            for edge, v in summary["bone_length"].items()
        ),
        "",
        *_reference_lines(summary.get("reference")),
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


# A stamp belongs to the capture nearest in stamp, when closer than half a frame at
# 30 Hz (the views of one frame set differ by the sync slop).
FRAME_MATCH_NS = 16_000_000


def frame_numbers(stamps_ns: np.ndarray) -> Any:
    """``frame_of(stamps)``: index of the nearest of sorted ``stamps_ns``, -1 when none is near."""
    ref = np.asarray(stamps_ns, dtype=np.int64)

    def frame_of(stamps: np.ndarray) -> np.ndarray:
        stamps = np.asarray(stamps, dtype=np.int64)
        if not len(ref):
            return np.full(len(stamps), -1, dtype=np.int64)
        at = np.searchsorted(ref, stamps)
        lo, hi = np.clip(at - 1, 0, len(ref) - 1), np.clip(at, 0, len(ref) - 1)
        pick = np.where(np.abs(ref[lo] - stamps) <= np.abs(ref[hi] - stamps), lo, hi)
        return np.where(np.abs(ref[pick] - stamps) <= FRAME_MATCH_NS, pick, -1).astype(np.int64)

    return frame_of


def describe_bag(
    bag: Path,
    out: Path,
    source: str,
    config: Any = None,
    estimator: Any = None,
    reference: Reference3D | None = None,
) -> dict[str, Any]:
    """Run the pipeline over a bag without ground truth; write its outputs and what they tell."""
    from ..offline.pipeline import PipelineConfig, bag_rig
    from .offline import run_bag_printing_progress, write_outputs
    from .report import tracks3d_from_outputs

    config = config or PipelineConfig()
    result = run_bag_printing_progress(bag, source, config, estimator)
    summary = summarize(result, bag_rig(bag), config.skeleton, reference)
    tracks = tracks3d_from_outputs(result.outputs)
    write_outputs(out, result, tracks, capture_numbers(result), config.skeleton)
    write_report(out, summary, {"input": str(bag), "source": source})
    return summary
