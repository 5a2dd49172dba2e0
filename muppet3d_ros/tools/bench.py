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
        print(f"wrote {args.out / 'bench.json'} and {args.out / 'bench.md'}")
    return 0
