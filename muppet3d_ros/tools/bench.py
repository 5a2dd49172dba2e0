"""Measure per-stage speed (pose, tracker, triangulation, fusion, ...) and print a table."""

from __future__ import annotations

import argparse
import importlib
import json
import pkgutil
import sys
from pathlib import Path

from .. import bench


def _stages() -> list[str]:
    modules = pkgutil.iter_modules(bench.__path__)
    return sorted(m.name for m in modules if not m.name.startswith("_"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "stages", nargs="*", help=f"stages to run (default: all of {', '.join(_stages())})"
    )
    parser.add_argument("--quick", action="store_true", help="fewer repetitions and sizes")
    parser.add_argument("--out", type=Path, help="also write the rows as JSON and markdown here")


def markdown_table(rows: list[dict]) -> str:
    """Rows of figures as a markdown table (columns in first-seen order)."""
    if not rows:
        return "(no rows)\n"
    cols: list[str] = []
    for row in rows:
        cols += [c for c in row if c not in cols]

    def fmt(v: object) -> str:
        return f"{v:.4g}" if isinstance(v, float) else str(v)

    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    lines += ["| " + " | ".join(fmt(r.get(c, "")) for c in cols) + " |" for r in rows]
    return "\n".join(lines) + "\n"


# The figure of each row that the plot shows, in order of preference.
PLOTTED = ("median_ms", "ms/image", "latency_ms_median", "median_us", "total_s", "ms")


def plot(results: dict[str, list[dict]], path: Path) -> None:
    """One horizontal bar chart per stage of the first figure each row has (log scale)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    panels = []
    for stage, rows in results.items():
        bars = []
        for row in rows:
            key = next((k for k in PLOTTED if isinstance(row.get(k), int | float)), None)
            if key is not None and row[key] > 0:
                label = " ".join(str(v) for k, v in row.items() if isinstance(v, str))
                for k in ("targets", "animals", "batch"):
                    if k in row:
                        label += f" {k}={row[k]}"
                bars.append((label.strip(), float(row[key]), key))
        if bars:
            panels.append((stage, bars))
    if not panels:
        return
    fig, axes = plt.subplots(
        len(panels), 1, figsize=(10, sum(0.8 + 0.28 * len(b) for _, b in panels)), squeeze=False
    )
    for ax, (stage, bars) in zip(axes[:, 0], panels, strict=True):
        labels, values, keys = zip(*bars, strict=True)
        ax.barh(range(len(values)), values, color="tab:blue")
        ax.set_yticks(range(len(values)), labels, fontsize=7)
        ax.invert_yaxis()
        ax.set_xscale("log")
        ax.set_title(f"{stage} ({', '.join(sorted(set(keys)))})", fontsize=9, loc="left")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    stages = args.stages or _stages()
    unknown = sorted(set(stages) - set(_stages()))
    if unknown:
        print(f"unknown bench stage(s) {unknown}; available: {_stages()}", file=sys.stderr)
        return 2
    results: dict[str, list[dict]] = {}
    for stage in stages:
        print(f"## {stage}", flush=True)
        module = importlib.import_module(f"{bench.__name__}.{stage}")
        rows = module.run_bench(quick=args.quick)
        results[stage] = rows
        print(markdown_table(rows), flush=True)
    if args.out:
        args.out.mkdir(parents=True, exist_ok=True)
        (args.out / "bench.json").write_text(json.dumps(results, indent=2))
        md = "".join(f"## {k}\n\n{markdown_table(v)}\n" for k, v in results.items())
        (args.out / "bench.md").write_text(md)
        plot(results, args.out / "bench.png")
        print(
            f"wrote {args.out / 'bench.json'}, {args.out / 'bench.md'} and {args.out / 'bench.png'}"
        )
    return 0
