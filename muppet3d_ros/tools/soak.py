"""Soak the detection graph: a long simulated stream at a fixed rate; memory and latency growth.

Example (an hour of frames at 30 Hz; ``--minutes 5`` for a short run)::

    ROS_DOMAIN_ID=65 muppet3d soak --minutes 60 --rate 30 --out soak_run

Starts one tracker per camera and the fusion node as processes, publishes a
looped simulated clip (stamped with the wall clock) into them and prints each
node's resident memory at the start and the end with its slope in MB per 10
minutes, and the median end-to-end latency of the first and the last decile
of the run. ``--json`` also writes the figures to a file.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from ..core.calibration import save_calibration
from ..live.detection_graph import DetectionGraph, detections_topic, rss_mb


@dataclass
class SoakReport:
    frames: int
    seconds: float
    rate_hz: float
    rss_mb: dict[str, tuple[float, float, float]]  # node -> (start, end, slope MB / 10 min)
    latency_ms: tuple[float, float]  # median of the first and of the last decile
    poses_received: int
    exit_codes: dict[str, int]


def _slope_per_10min(samples: list[tuple[float, float]]) -> float:
    t = np.array([s[0] for s in samples])
    v = np.array([s[1] for s in samples])
    ok = np.isfinite(v)
    if ok.sum() < 2 or np.ptp(t[ok]) <= 0:
        return float("nan")
    return float(np.polyfit(t[ok], v[ok], 1)[0] * 600.0)


def soak(
    workdir: Path,
    frames: int,
    rate_hz: float = 30.0,
    n_animals: int = 10,
    clip_s: float = 60.0,
    sample_period_s: float = 10.0,
    progress: Callable[[str], None] | None = None,
) -> SoakReport:
    """Publish ``frames`` frame sets of a looped simulated clip at ``rate_hz`` into the graph.

    Stamps are the wall clock at publication (so time never jumps back and
    latency is receive time minus stamp); the clip's frames repeat, so the
    birds jump at each wrap and identities are retired and founded afresh,
    which exercises the growth of every table in the graph.
    """
    from std_msgs.msg import Header

    from muppet3d_ros.msg import Detection2DArray

    from ..nodes.convert import detections_to_msg
    from ..nodes.topics import ns_to_stamp
    from ..sim.noise import noisy_sequence
    from ..sim.scenario import Scenario
    from ..sim.sequence import generate

    seq = generate(Scenario(n_animals=n_animals, duration_s=clip_s, seed=5))
    clip = noisy_sequence(seq)
    cameras = seq.rig.names
    messages = [
        [detections_to_msg(det, Header(frame_id=seq.rig[c].frame_id)) for c, det in enumerate(v)]
        for v in clip
    ]
    workdir = Path(workdir)
    workdir.mkdir(parents=True, exist_ok=True)
    save_calibration(seq.rig, workdir / "calibration.yaml")
    calibration = str(workdir / "calibration.yaml")
    with DetectionGraph(workdir, cameras, record=False, calibration=calibration) as g:
        pubs = {
            c: g.node.create_publisher(Detection2DArray, detections_topic(c), 100) for c in cameras
        }
        g.spin_until(lambda: all(p.get_subscription_count() >= 1 for p in pubs.values()), 30)
        g.spin(1.0)
        pids = {s.fqn: g.pid(s.fqn) for s in g.specs}
        rss: dict[str, list[tuple[float, float]]] = {k: [] for k in pids}
        t0 = time.monotonic()
        next_sample = t0
        period = 1.0 / rate_hz
        for k in range(frames):
            due = t0 + k * period
            while (now := time.monotonic()) < due:
                g.executor.spin_once(timeout_sec=max(0.0, due - now))
            if now >= next_sample:
                for fqn, pid in pids.items():
                    rss[fqn].append((now - t0, rss_mb(pid)))
                next_sample += sample_period_s
                if progress is not None:
                    progress(
                        f"{k}/{frames} frames, {len(g.poses)} poses, "
                        + ", ".join(f"{f} {rss[f][-1][1]:.0f} MB" for f in pids)
                    )
            stamp = ns_to_stamp(time.time_ns())
            for c, cam in enumerate(cameras):
                msg = messages[k % len(messages)][c]
                msg.header.stamp = stamp
                pubs[cam].publish(msg)
        seconds = time.monotonic() - t0
        for fqn, pid in pids.items():
            rss[fqn].append((seconds, rss_mb(pid)))
        g.settle(quiet_s=1.0)
        result = g.finish()
    lat = np.array([(p.recv_ns - p.stamp_ns) * 1e-6 for p in result.poses])
    tenth = max(1, len(lat) // 10)
    return SoakReport(
        frames=frames,
        seconds=seconds,
        rate_hz=frames / seconds,
        rss_mb={
            k: (v[0][1], v[-1][1], _slope_per_10min(v[len(v) // 10 :])) for k, v in rss.items()
        },
        latency_ms=(
            (float(np.median(lat[:tenth])), float(np.median(lat[-tenth:])))
            if len(lat)
            else (float("nan"), float("nan"))
        ),
        poses_received=len(result.poses),
        exit_codes=result.exit_codes,
    )


def add_arguments(parser: argparse.ArgumentParser) -> None:
    length = parser.add_mutually_exclusive_group()
    length.add_argument("--minutes", type=float, default=None, help="length at --rate (default 60)")
    length.add_argument("--frames", type=int, default=None, help="frame sets to publish")
    parser.add_argument("--rate", type=float, default=30.0, help="frame sets per second (30)")
    parser.add_argument("--animals", type=int, default=10, help="simulated birds (10)")
    parser.add_argument("--clip", type=float, default=60.0, help="simulated clip length, s (60)")
    parser.add_argument("--sample", type=float, default=10.0, help="RSS sample period, s (10)")
    parser.add_argument("--out", type=Path, default=None, help="work dir for node logs (temp)")
    parser.add_argument("--json", type=Path, default=None, help="write the figures here")


def run(args: argparse.Namespace) -> int:
    if args.rate <= 0 or args.clip <= 0 or args.sample <= 0:
        print("--rate, --clip and --sample must be > 0", file=sys.stderr)
        return 2
    frames = args.frames or round((args.minutes or 60.0) * 60.0 * args.rate)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    with tempfile.TemporaryDirectory() as tmp:
        work = args.out or Path(tmp)
        report = soak(
            work,
            frames,
            rate_hz=args.rate,
            n_animals=args.animals,
            clip_s=args.clip,
            sample_period_s=args.sample,
            progress=lambda line: print(line, file=sys.stderr, flush=True),
        )
    print(
        f"{report.frames} frame sets in {report.seconds:.0f} s ({report.rate_hz:.1f} Hz), "
        f"{report.poses_received} pose messages received"
    )
    print("\n| node | RSS start (MB) | RSS end (MB) | slope (MB / 10 min) |")
    print("|---|---|---|---|")
    for node, (start, end, slope) in report.rss_mb.items():
        print(f"| {node} | {start:.1f} | {end:.1f} | {slope:+.2f} |")
    first, last = report.latency_ms
    print(f"\nlatency median, first decile {first:.1f} ms, last decile {last:.1f} ms")
    print(f"exit codes {report.exit_codes}")
    if args.json:
        args.json.write_text(json.dumps(dataclasses.asdict(report), indent=2) + "\n")
    return 0 if set(report.exit_codes.values()) == {0} else 1
