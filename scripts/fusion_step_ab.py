"""Fusion step time of this tree against a git revision, in alternating runs.

    .venv/bin/python scripts/fusion_step_ab.py 696e8a2 [--rounds 24] [--animals 10]

Checks the revision out into a temporary worktree and starts one worker
process per tree, each with its own ``muppet3d_ros`` imported. The workers
then take turns (A B, B A, ...) fusing the same frames of ``bench fusion``'s
timing scene (``timing_frames``) with a fresh ``Fusion`` and default
configuration, so a slow spell of a shared machine falls on both alike.
Prints each tree's fastest and median pass (median step time of a pass) and
the revision's figures over this tree's: the ratio of the fastest passes and
the median of the per-round ratios.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
FRAMES = 200
WARMUP = 10

WORKER = """
import sys, time
sys.path.insert(0, sys.argv[1])
import numpy as np
from muppet3d_ros.bench.fusion import timing_frames
from muppet3d_ros.core.fusion import Fusion, FusionConfig
rig, frames = timing_frames(int(sys.argv[2]), int(sys.argv[3]))
print("ready", flush=True)
for _ in sys.stdin:
    fusion = Fusion(rig, FusionConfig())
    times = []
    for fs in frames:
        t0 = time.perf_counter()
        fusion.step(fs)
        times.append(time.perf_counter() - t0)
    print(float(np.median(times[int(sys.argv[4]):])) * 1e3, flush=True)
"""


def _worker(tree: Path, animals: int) -> subprocess.Popen:
    cmd = [sys.executable, "-c", WORKER, str(tree), str(animals), str(FRAMES), str(WARMUP)]
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True)
    if proc.stdout.readline().strip() != "ready":
        raise RuntimeError(f"the worker for {tree} did not start; run it by hand to see why")
    return proc


def _pass(proc: subprocess.Popen) -> float:
    proc.stdin.write("go\n")
    proc.stdin.flush()
    return float(proc.stdout.readline())


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("revision", help="git revision to compare with (e.g. 696e8a2)")
    parser.add_argument("--rounds", type=int, default=24, help="passes of each tree")
    parser.add_argument("--animals", type=int, default=10)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        base = Path(tmp) / "base"
        subprocess.run(
            ["git", "-C", str(ROOT), "worktree", "add", "--detach", str(base), args.revision],
            check=True,
            capture_output=True,
        )
        try:
            workers = [_worker(ROOT, args.animals), _worker(base, args.animals)]
            ms = np.zeros((args.rounds, 2))
            for r in range(args.rounds):
                for i in (0, 1) if r % 2 == 0 else (1, 0):
                    ms[r, i] = _pass(workers[i])
            for w in workers:
                w.stdin.close()
                w.wait()
        finally:
            subprocess.run(
                ["git", "-C", str(ROOT), "worktree", "remove", "--force", str(base)], check=True
            )
    for i, name in enumerate(("this tree", args.revision)):
        print(f"{name}: fastest pass {ms[:, i].min():.3f} ms, median {np.median(ms[:, i]):.3f} ms")
    ratio = ms[:, 0] / ms[:, 1]
    print(
        f"this tree / {args.revision}: fastest passes {ms[:, 0].min() / ms[:, 1].min():.3f}, "
        f"median of the rounds' ratios {np.median(ratio):.3f} "
        f"(quartiles {np.percentile(ratio, 25):.3f}-{np.percentile(ratio, 75):.3f}), "
        f"{args.rounds} rounds, {args.animals} animals x 4 views"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
