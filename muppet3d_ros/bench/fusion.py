"""Fusion: step time per number of animals, and simulated accuracy of every identity mode.

Every mode runs in the same process on the same frames, the paper code's
(``paper``) beside ours; ``x_default`` is a row's median step time over the
default mode's.

:func:`run_scenario` plays a simulated recording through the offline pipeline
(detector noise -> SORT per camera -> :class:`~muppet3d_ros.core.fusion.Fusion`)
and :func:`score_run` scores it as 3D-MuPPET does: 3D MOT on the bottom keel
with a 30 mm gate (py-motmetrics, squared distances) and the 3D keypoint error
(median, RMSE, PCK05/PCK10 against the largest GT keypoint distance).
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np

from muppet3d_ros.core.camera import Rig
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.fusion import (
    STATE_TENTATIVE,
    Fusion,
    FusionConfig,
    FusionOutput,
)
from muppet3d_ros.core.identity import MODES, IdentityConfig
from muppet3d_ros.core.keypoints import BOTTOM_KEEL
from muppet3d_ros.core.paper_sort import PaperSort
from muppet3d_ros.core.sort import Sort, SortConfig
from muppet3d_ros.core.sync import FrameSet
from muppet3d_ros.eval.mot import Tracks, evaluate_mot3d
from muppet3d_ros.eval.pose_metrics import evaluate_poses
from muppet3d_ros.sim.noise import DetectionNoise, frame_rng, noisy_detections
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import SimSequence, generate

#: 3D-MuPPET's SORT setting.
PAPER_SORT = SortConfig(max_age=10)
#: Largest mean keypoint distance at which a prediction is scored against a GT animal.
POSE_MATCH_M = 0.1

ViewHook = Callable[[int, dict[str, Detections]], None]


@dataclass
class SimRun:
    """What one simulated run produced."""

    seq: SimSequence
    outputs: list[FusionOutput]
    step_ms: np.ndarray
    tracked: list[dict[str, Detections]] = field(repr=False, default_factory=list)
    # Paper mode: the frame at which upstream's code would have stopped (None: it ran through).
    upstream_fails_at: int | None = None


def tracked_views(
    seq: SimSequence,
    noise: DetectionNoise | None = None,
    tracker: Callable[[], Sort | PaperSort] = lambda: Sort(PAPER_SORT),
) -> list[dict[str, Detections]]:
    """Detector output of every frame through one ``tracker()`` per camera:
    ``[t] -> {camera: tracked}``."""
    trackers = [tracker() for _ in seq.rig]
    out = []
    for t in range(seq.n_frames):
        views = {}
        for c, cam in enumerate(seq.rig):
            if not seq.camera_active[t, c]:
                continue
            det = noisy_detections(seq, t, c, frame_rng(seq.scenario.seed, t, c), noise)
            views[cam.name] = trackers[c].update(det)
        out.append(views)
    return out


def run_scenario(
    scenario: Scenario,
    config: FusionConfig | None = None,
    noise: DetectionNoise | None = None,
    hook: ViewHook | None = None,
    seq: SimSequence | None = None,
    tracked: list[dict[str, Detections]] | None = None,
) -> SimRun:
    """Run the offline pipeline over a simulated scenario.

    ``hook(t, views)`` may edit the tracked views of frame ``t`` in place before
    fusion (to inject faults, e.g. swapped track ids). ``seq`` and ``tracked``
    reuse an earlier generation (to compare configurations on one input).
    """
    seq = generate(scenario) if seq is None else seq
    tracked = tracked_views(seq, noise) if tracked is None else tracked
    fusion = Fusion(seq.rig, config)
    outputs, times = [], []
    for t, views in enumerate(tracked):
        views = {n: d.select(slice(None)) for n, d in views.items()}
        if hook is not None:
            hook(t, views)
        frame_set = FrameSet(int(seq.stamps_ns[t]), views)
        t0 = time.perf_counter()
        outputs.append(fusion.step(frame_set))
        times.append(time.perf_counter() - t0)
    failure = fusion.identity.paper_failure
    return SimRun(seq, outputs, np.array(times) * 1e3, tracked, failure.frame if failure else None)


def predicted_tracks(outputs: list[FusionOutput]) -> Tracks:
    """Bottom-keel positions of the reported (non-tentative) identities as MOT rows."""
    frame, ids, pos = [], [], []
    for f, out in enumerate(outputs):
        keel = out.keypoints[:, BOTTOM_KEEL]
        ok = np.isfinite(keel).all(axis=1) & (out.state != STATE_TENTATIVE)
        frame += [f] * int(ok.sum())
        ids += out.ids[ok].tolist()
        pos.append(keel[ok])
    return Tracks(frame, ids, np.concatenate(pos) if pos else np.zeros((0, 3)), None)


def gt_tracks(seq: SimSequence) -> Tracks:
    """Ground-truth bottom-keel positions as MOT rows."""
    keel = seq.poses3d[:, :, BOTTOM_KEEL]
    f, a = np.nonzero(np.isfinite(keel).all(axis=-1))
    return Tracks(f, seq.ids[a], keel[f, a], None)


def stacked_poses(outputs: list[FusionOutput]) -> np.ndarray:
    """``(F, M_max, K, 3)`` reported poses per frame, NaN padded."""
    m = max((len(o.ids) for o in outputs), default=0)
    k = outputs[0].keypoints.shape[1] if outputs else 0
    out = np.full((len(outputs), m, k, 3), np.nan)
    for f, o in enumerate(outputs):
        ok = o.state != STATE_TENTATIVE
        out[f, : ok.sum()] = o.keypoints[ok]
    return out


def score_run(run: SimRun, frames: slice = slice(None)) -> dict:
    """3D MOT (bottom keel, 30 mm) and 3D keypoint accuracy of a run over ``frames``."""
    idx = np.arange(run.seq.n_frames)[frames]
    gt = gt_tracks(run.seq)
    pred = predicted_tracks(run.outputs)
    sel_g, sel_p = np.isin(gt.frame, idx), np.isin(pred.frame, idx)
    mot = evaluate_mot3d(gt.select(sel_g), pred.select(sel_p))
    summary, _ = evaluate_poses(
        run.seq.poses3d[idx],
        stacked_poses([run.outputs[i] for i in idx]),
        max_distance=POSE_MATCH_M,
    )
    acc = summary["overall"]
    return {
        "mota": mot["MOTA"],
        "idsw": int(mot["IDS"]),
        "idf1": mot["IDF1"],
        "hota": mot["HOTA"],
        "median_mm": acc["median"] * 1e3,
        "rmse_mm": acc["rmse"] * 1e3,
        "pck05": acc["pck05"],
        "pck10": acc["pck10"],
        "ids_made": len({int(i) for o in run.outputs for i in o.ids}),
    }


def _percentiles(ms: np.ndarray) -> dict:
    return {"median_ms": float(np.median(ms)), "p99_ms": float(np.percentile(ms, 99))}


def timing_frames(n_animals: int, n_frames: int, seed: int = 0) -> tuple[Rig, list[FrameSet]]:
    """Frame sets of ``n_animals`` birds flying on a lattice through the simulator's rig.

    The simulated arena floor holds about 30 birds, so for timing larger groups
    the birds fill the volume above it as well: a 3D lattice 0.35 m apart,
    drifting slowly, each with the simulator's bird shape, seen through the
    simulator's four cameras with 1 px keypoint noise and perfect track ids.
    """
    seq = generate(Scenario(n_animals=1, duration_s=0.1, seed=seed))
    rig = seq.rig
    shape = seq.poses3d[0, 0] - np.nanmean(seq.poses3d[0, 0], axis=0)
    side = int(np.ceil(n_animals ** (1 / 3)))
    grid = np.stack(np.meshgrid(*[np.arange(side)] * 3, indexing="ij"), -1).reshape(-1, 3)
    start = (grid[:n_animals] - (side - 1) / 2) * 0.35 + [0.0, 0.0, 0.6]
    rng = np.random.default_rng(seed)
    velocity = rng.normal(0, 0.05, (n_animals, 3))
    frames = []
    for f in range(n_frames):
        stamp = int(f * 1e9 / 30)
        pose = (start + velocity * f / 30)[:, None] + shape[None]
        views = {}
        for cam in rig:
            uv = cam.project(pose) + rng.normal(0, 1.0, (n_animals, len(shape), 2))
            seen = cam.in_image(uv).all(axis=1)
            kp = np.concatenate([uv, np.full((*uv.shape[:-1], 1), 0.9)], axis=-1)[seen]
            boxes = np.concatenate([kp[..., :2].min(1) - 4, kp[..., :2].max(1) + 4], axis=1)
            views[cam.name] = Detections(
                boxes,
                np.ones(len(kp)),
                kp,
                np.nonzero(seen)[0] + 1,
                np.ones(len(kp), bool),
                stamp_ns=stamp,
                camera=cam.name,
            )
        frames.append(FrameSet(stamp, views))
    return rig, frames


def time_steps(
    rig: Rig, frames: list[FrameSet], config: FusionConfig, skip: int = 10, runs: int = 3
) -> dict:
    """Median and p99 of :meth:`Fusion.step` over ``frames`` after the first ``skip``.

    The frames are fused ``runs`` times by fresh fusions; the run with the lowest
    median is reported, with the highest run median beside it. On a shared
    machine other processes only ever add time, so the best run is the closest
    to the code's own cost (the reasoning of ``timeit``'s documentation), and
    the worst shows how far interference went.
    """
    results = []
    for _ in range(runs):
        fusion = Fusion(rig, config)
        times = []
        for fs in frames:
            t0 = time.perf_counter()
            fusion.step(fs)
            times.append(time.perf_counter() - t0)
        results.append(_percentiles(np.array(times[skip:]) * 1e3))
    best = min(results, key=lambda r: r["median_ms"])
    return {**best, "worst_run_median_ms": max(r["median_ms"] for r in results)}


def run_bench(quick: bool) -> list[dict]:
    """Step time for 1..50 animals x 4 views in every mode, and the default one without
    its camera check (best of 3 runs, see :func:`time_steps`), then each on a simulated run."""
    rows = []
    n_frames = 150 if quick else 300
    sizes = (1, 10, 50) if quick else (1, 2, 5, 10, 30, 50)
    base = FusionConfig()

    def modes(n_animals: int) -> dict[str, FusionConfig]:
        # The paper's code is told the number of animals; the other modes ignore it.
        out = {
            m: replace(base, identity=replace(base.identity, mode=m, num_animals=n_animals))
            for m in MODES
        }
        # What the per-camera consistency check costs, in the same run.
        out["reassociate, no camera check"] = replace(out["reassociate"], check_consistency=False)
        return out

    for n in sizes:
        rig, frames = timing_frames(n, n_frames)
        case = [
            {"case": f"step, {n} animals x 4 views", "mode": mode, **time_steps(rig, frames, cfg)}
            for mode, cfg in modes(n).items()
        ]
        rows += _relative_to_default(case)
    sc = Scenario(n_animals=10, duration_s=10.0 if quick else 60.0, seed=0)
    seq = generate(sc)
    tracked = tracked_views(seq)
    # The paper's code is fed the top N of the raw detections through its own SORT.
    paper_tracked = tracked_views(seq, tracker=lambda: PaperSort(sc.n_animals, PAPER_SORT))
    case = []
    for mode, cfg in modes(sc.n_animals).items():
        run = run_scenario(sc, cfg, seq=seq, tracked=paper_tracked if mode == "paper" else tracked)
        end = run.upstream_fails_at
        case.append(
            {
                "case": f"sim 10 birds, {sc.duration_s:g} s, 4 views",
                "mode": mode,
                **_percentiles(run.step_ms[10:]),
                # Where upstream's code stops, only the frames before are scored (partial).
                **(score_run(run, slice(0, end)) if end != 0 else {}),
                **(
                    {"upstream_fails_at_frame": end, "scores": "partial"} if end is not None else {}
                ),
            }
        )
    return rows + _relative_to_default(case)


def _relative_to_default(case: list[dict]) -> list[dict]:
    """Each row's median step time over the default mode's, all measured in this run."""
    default = next(r for r in case if r["mode"] == IdentityConfig().mode)
    return [{**r, "x_default": r["median_ms"] / default["median_ms"]} for r in case]
