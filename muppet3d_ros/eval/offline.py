"""Score the offline pipeline on a bag with ground truth or on a 3D-POP sequence.

Both entry points run :mod:`muppet3d_ros.offline.pipeline`, write what it produced
(``tracks3d.csv``, MOTChallenge files: ``mot/<cam>.txt`` 2D tracks and
``mot/3d.txt`` the skeleton's anchor keypoint, the pigeon's bottom keel) and then
:func:`~muppet3d_ros.eval.report.evaluate` (``metrics.json``, ``report.md``, plots)
into one directory.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from ..core.keypoints import PIGEON, Skeleton
from ..core.paper import PaperFailure
from ..offline.pipeline import Pipeline, PipelineConfig, PipelineResult, run_on_bag
from .bag_truth import place_tracks3d, read_bag_truth, view2d
from .mot import boxes_xyxy_to_xywh, tracks_from_slots, write_mot2d, write_mot3d
from .pop3d import load_sequence
from .report import Tracks3D, View2D, evaluate, tracks3d_from_outputs, write_tracks3d_csv


def progress_printer(label: str, every_s: float = 2.0) -> Callable[[int, int], None]:
    """A ``progress(done, total)`` callback printing rate and time left every few seconds."""
    start = time.monotonic()
    last = [start]

    def report(done: int, total: int) -> None:
        now = time.monotonic()
        if now - last[0] < every_s and done < total:
            return
        last[0] = now
        rate = done / max(now - start, 1e-9)
        left = (total - done) / rate if rate > 0 else float("nan")
        print(
            f"[{label}] {done}/{total} frames, {rate:.1f} frames/s, {left:.0f} s left",
            file=sys.stderr,
            flush=True,
        )

    return report


def run_bag_printing_progress(
    bag: Path, source: str, config: Any = None, estimator: Any = None
) -> PipelineResult:
    """:func:`run_on_bag` with a progress line on stderr, as every eval command shows it."""
    return run_on_bag(
        bag,
        source=source,
        config=config,
        estimator=estimator,
        progress=progress_printer(f"eval {source}"),
    )


def with_num_animals(config: PipelineConfig, count: Callable[[], int]) -> PipelineConfig:
    """``config`` with ``num_animals`` from ``count()`` where the paper mode needs it unset."""
    if config.num_animals or config.mode != "paper":
        return config
    return replace(config, num_animals=int(count()))


def scored_window(start: int, end: int, frames: int, failure: PaperFailure | None) -> str:
    """What part of a sequence the scores cover, in words; empty for the whole of it."""
    parts = []
    if failure is not None:
        parts.append(
            f"upstream's method fails on this sequence at frame {end} ({failure.reason}): "
            f"the scores are partial, over frames {start}-{end - 1} of {frames} only"
        )
    if start:
        parts.append(
            f"restarted at frame {start}: frames 0-{start - 1} were left out of the run and "
            "the scores, as the 3D-MuPPET authors started their sequence 59 at frame 90"
        )
    return "; ".join(parts)


def frames_of_view(view: View2D, keep: slice) -> View2D:
    """``view`` on the frames ``keep`` only."""
    return View2D(
        view.gt_keypoints[keep],
        view.gt_boxes[keep],
        view.gt_ids,
        view.pred_keypoints[keep],
        view.pred_boxes[keep],
        view.pred_track_ids[keep],
    )


def write_outputs(
    out: Path,
    result: PipelineResult,
    tracks: Tracks3D,
    frame_of: Callable[[np.ndarray], np.ndarray],
    skeleton: Skeleton = PIGEON,
) -> np.ndarray:
    """``tracks3d.csv`` and the MOT files of one run; ``frame_of(stamps_ns)`` numbers frames.

    Returns the frame number of every fused frame set (-1: on no frame, left out).
    """
    out.mkdir(parents=True, exist_ok=True)
    frames = frame_of(tracks.stamps_ns)
    on = frames >= 0
    write_tracks3d_csv(
        out / "tracks3d.csv",
        frames[on],
        tracks.stamps_ns[on],
        tracks.ids[on],
        tracks.keypoints[on],
        tracks.confidence[on],
        tracks.views[on],
        skeleton.keypoints,
    )
    mot = out / "mot"
    mot.mkdir(exist_ok=True)
    anchor = tracks.keypoints[on][:, :, skeleton.anchor]
    write_mot3d(mot / "3d.txt", tracks_from_slots(anchor, tracks.ids[on], frames[on]))
    for cam, dets in result.tracks.items():
        det_frames = frame_of(np.array([d.stamp_ns for d in dets], dtype=np.int64))
        rows = [
            (f, tid, box)
            for f, det in zip(det_frames.tolist(), dets, strict=True)
            if f >= 0
            for tid, box in zip(det.track_ids.tolist(), det.boxes, strict=True)
        ]
        if rows:
            f, ids, boxes = (np.array(c) for c in zip(*rows, strict=True))
            values = boxes_xyxy_to_xywh(boxes)[:, None, :]
            write_mot2d(mot / f"{cam}.txt", tracks_from_slots(values, ids[:, None], f))
    return frames


def evaluate_bag(
    bag: Path,
    out: Path,
    source: str = "detections",
    config: PipelineConfig | None = None,
    estimator: Any = None,
    match: str = "assignment",
    start_frame: int = 0,
) -> dict:
    """Run the pipeline over ``bag`` (its images or its ``detections`` topics) and score it.

    The ``paper`` identity mode needs the number of animals; unless ``config``
    gives it, it is the number of animals in the bag's ground truth. Where
    paper mode reports that upstream's code would have stopped, only the
    frames before that one are scored, and the metrics say so
    (``meta.scored_window``, ``meta.upstream_failure``). ``start_frame`` > 0
    leaves the frames before it out of the run and the scores (3D-MuPPET's
    own evaluation starts its sequence 59 at frame 90). With ``config.every`` k > 1
    the run and the scores take every k-th capture only (a shedding pose node's output).
    """
    config = config or PipelineConfig()
    skeleton = config.skeleton
    stamps = read_bag_truth(bag, (), skeleton).stamps_ns
    config = with_num_animals(config, lambda: len(read_bag_truth(bag, (), skeleton).ids))
    if start_frame:
        if not 0 < start_frame < len(stamps):
            raise ValueError(
                f"--start-frame {start_frame} is outside the bag's {len(stamps)} frames"
            )
        config = replace(config, start_ns=int(stamps[start_frame]))
    result = run_bag_printing_progress(bag, source, config, estimator)
    cameras = list(result.tracks)
    truth = read_bag_truth(bag, cameras, skeleton)
    tracks = tracks3d_from_outputs(result.outputs)
    pred3d, pred_ids, off_frames = place_tracks3d(truth, tracks)
    write_outputs(out, result, tracks, truth.frame_of, skeleton)
    views: dict[str, View2D] = {
        cam: view2d(truth, cam, result.tracks[cam]) for cam in cameras if cam in truth.cameras
    }
    end = len(stamps)
    if result.paper_failure_ns is not None:
        end = int(truth.frame_of(np.array([result.paper_failure_ns]))[0])
    window = scored_window(start_frame, end, len(stamps), result.paper_failure)
    # With every k-th capture kept, the scores cover those captures (0, k, 2k, ...) only.
    every = config.every
    keep = slice(start_frame + (-start_frame) % every, end, every)
    return evaluate(
        out,
        gt3d=truth.poses3d[keep],
        gt_ids=truth.ids,
        pred3d=pred3d[keep],
        pred_ids=pred_ids[keep],
        frames=np.arange(len(stamps))[keep],
        views={cam: frames_of_view(v, keep) for cam, v in views.items()},
        match=match,
        skeleton=skeleton,
        meta={
            **({"scored_window": window} if window else {}),
            **(
                {"upstream_failure": {"frame": end, "reason": result.paper_failure.reason}}
                if result.paper_failure
                else {}
            ),
            "input": str(bag),
            "source": source,
            "skeleton": skeleton.name,
            "mode": config.fusion().identity.mode,
            "frames": len(truth.stamps_ns),
            "frame_sets_fused": len(result.outputs),
            **({"every": every} if every > 1 else {}),
            "outputs_off_frames": off_frames,
            "pipeline_counters": result.counters,
            "interrupted": result.interrupted,
        },
    )


def evaluate_pop3d(
    sequence: Path,
    out: Path,
    estimator: Any,
    config: PipelineConfig | None = None,
    match: str = "assignment",
    max_frames: int | None = None,
) -> dict:
    """Run pose estimation and the pipeline on a 3D-POP sequence's videos and score it.

    Video frame ``i`` is taken as annotation frame ``seq.frames[0] + i`` (the
    videos of a 3D-POP sequence start at its first annotated frame).
    """
    config = config or PipelineConfig()
    if config.skeleton.keypoints != PIGEON.keypoints:
        raise ValueError(
            f"3D-POP sequences are pigeons; skeleton {config.skeleton.name!r} does not fit "
            "(leave --skeleton at pigeon)"
        )
    seq = load_sequence(sequence)
    config = with_num_animals(config, lambda: seq.num_individuals)
    pipeline = Pipeline(seq.rig, seq.cameras, config)
    videos = [seq.iter_video(cam) for cam in seq.cameras]
    period_ns = 1_000_000_000 // 30
    total = len(seq.frames) if max_frames is None else min(max_frames, len(seq.frames))
    progress = progress_printer("eval 3D-POP")
    try:
        for i in range(total):
            frames = [next(v, None) for v in videos]
            if any(f is None for f in frames):
                break
            images = [img for _, img in frames]  # type: ignore[misc]
            for cam, det in zip(seq.cameras, estimator.predict(images), strict=True):
                det.camera, det.stamp_ns = cam, int(seq.frames[i] - seq.frames[0]) * period_ns
                pipeline.push(det)
            progress(i + 1, total)
    except KeyboardInterrupt:
        pipeline.result.interrupted = True
        print("interrupted: scoring the frames processed so far", file=sys.stderr)
    pipeline.finish()
    result = pipeline.result
    tracks = tracks3d_from_outputs(result.outputs)
    F, M = len(seq.frames), tracks.ids.shape[1]

    def frame_of(stamps_ns: np.ndarray) -> np.ndarray:
        index = (np.asarray(stamps_ns) + period_ns // 2) // period_ns
        return np.where(index < F, index, -1).astype(np.int64)

    frame = write_outputs(out, result, tracks, frame_of)
    pred3d = np.full((F, M, *tracks.keypoints.shape[2:]), np.nan)
    pred_ids = np.full((F, M), -1, dtype=np.int64)
    ok = frame >= 0
    pred3d[frame[ok]], pred_ids[frame[ok]] = tracks.keypoints[ok], tracks.ids[ok]
    return evaluate(
        out,
        gt3d=seq.keypoints3d,
        gt_ids=np.arange(len(seq.subjects)),
        pred3d=pred3d,
        pred_ids=pred_ids,
        frames=seq.frames,
        match=match,
        num_animals=seq.num_individuals,
        meta={"sequence": seq.path.name, "frames_run": total, "interrupted": result.interrupted},
    )
