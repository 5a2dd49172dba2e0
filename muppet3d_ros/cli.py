"""``muppet3d``: the command-line tools (simulator, training, evaluation, benchmarks, demo).

Each subcommand lives in ``muppet3d_ros/tools/<name>.py`` with ``add_arguments``
and ``run``; it is imported only when used, so one tool's heavy imports
(torch) never slow down another.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import pkgutil
import sys

from . import tools


def _subcommands() -> dict[str, str]:
    """Subcommand name -> module name, for every module in ``muppet3d_ros.tools``."""
    return {
        info.name.replace("_", "-"): f"{tools.__name__}.{info.name}"
        for info in pkgutil.iter_modules(tools.__path__)
        if not info.name.startswith("_")
    }


def _summary(module_name: str) -> str:
    """First docstring line of a tool module, read without importing it."""
    spec = importlib.util.find_spec(module_name)
    if spec is None or spec.origin is None:
        return ""
    with open(spec.origin, encoding="utf-8") as f:
        doc = ast.get_docstring(ast.parse(f.read())) or ""
    return doc.strip().splitlines()[0] if doc.strip() else ""


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    commands = _subcommands()
    parser = argparse.ArgumentParser(
        prog="muppet3d", description="muppet3d_ros tools: simulate, train, evaluate, benchmark."
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = argv[0] if argv and argv[0] in commands else None
    for name, module_name in sorted(commands.items()):
        help_text = _summary(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == chosen:
            module = importlib.import_module(module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    args = parser.parse_args(argv)
    if not getattr(args, "_run", None):
        parser.print_help()
        return 0 if not argv else 2
    try:
        return int(args._run(args) or 0)
    except KeyboardInterrupt:
        print("interrupted; what was written so far is kept", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
