"""Write docs/nodes.md, every node's parameters and topics, from the nodes themselves.

Each node is built in this process, as ``graph_node`` builds it, with only the
parameters it cannot start without; what it declared (name, type, value,
description, read-only) and the topics it publishes and subscribes to are
read back from it. The page therefore cannot drift from the code: the tests
compare it with a fresh one (``muppet3d ros-docs --check``).
"""

from __future__ import annotations

import argparse
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

from rclpy.parameter import Parameter

ROOT = Path(__file__).resolve().parents[2]
PAGE = ROOT / "docs" / "nodes.md"
SAMPLE_BAG = ROOT / "bags" / "sample" / "bag"
#: rclpy's own parameters that it declares without a description.
_ROS_STANDARD = {"use_sim_time": "rclpy: the node's clock follows /clock"}
#: Topics every rclpy node has; not the node's own.
_EVERY_NODE = {"/rosout", "/parameter_events"}


def _starts(workdir: Path) -> list[tuple[str, str, list[str]]]:
    """``(executable, namespace, parameters it needs)`` of each documented node."""
    return [
        ("pose_node", "/cam0", []),
        ("tracker_node", "/cam0", []),
        ("fusion_node", "/", ["cameras:=[cam0, cam1, cam2, cam3]"]),
        ("pose_follower", "/", []),
        ("bag_player", "/", [f"bag:={SAMPLE_BAG}"]),
        ("bag_recorder", "/", [f"output:={workdir / 'bag'}"]),
    ]


def _value(param: Any) -> str:
    value = param.value
    if value is None:
        return "unset"
    if isinstance(value, str):
        return f'"{value}"'
    if isinstance(value, list | tuple) or hasattr(value, "tolist"):
        return "[" + ", ".join(f'"{v}"' if isinstance(v, str) else str(v) for v in value) + "]"
    return str(value)


def describe(node: Any, given: list[str]) -> str:
    """A node's section: its parameters, then its publishers and subscriptions."""
    set_here = {g.partition(":=")[0] for g in given}
    lines = [
        f"## {node.get_name()}",
        "",
        f"Built in namespace `{node.get_namespace()}`"
        + (f" with `{'`, `'.join(given)}`" if given else "")
        + ".",
        "",
        "| parameter | type | value | description |",
        "|---|---|---|---|",
    ]
    descriptors = node.describe_parameters(sorted(node._parameters))
    for name, desc in zip(sorted(node._parameters), descriptors, strict=True):
        param = node._parameters[name]  # uninitialised ones (lists without default) too
        text = (desc.description or _ROS_STANDARD.get(name, "")).replace("|", "\\|")
        text = text.replace("\n", " ")
        if desc.read_only and "read-only" not in text:
            text = f"{text} (read-only)".strip()
        value = "(set here)" if name in set_here else f"`{_value(param)}`"
        kind = Parameter.Type(desc.type).name.lower()  # as declared, set or not
        lines.append(f"| `{name}` | {kind} | {value} | {text} |")
    for title, endpoints in (("publishes", node.publishers), ("subscribes", node.subscriptions)):
        rows = sorted(
            (e.topic_name, f"{e.msg_type.__module__.split('.')[0]}/{e.msg_type.__name__}")
            for e in endpoints
            if e.topic_name not in _EVERY_NODE
        )
        lines += ["", f"{title.capitalize()}:", ""]
        lines += [f"- `{topic}` ({kind})" for topic, kind in rows] or ["- nothing"]
    return "\n".join(lines) + "\n"


@contextmanager
def _ros() -> Iterator[None]:
    import rclpy

    rclpy.init(args=[])
    try:
        yield
    finally:
        rclpy.shutdown()


def generate() -> str:
    """The page, from nodes built now."""
    from ..nodes.graph_node import NODE_CLASSES

    sections = [
        "# Nodes: parameters and topics\n\n"
        "Written by `muppet3d ros-docs` from the nodes themselves (each built with only the "
        "parameters it needs); the tests check it is current. Relative topics resolve in "
        "the node's namespace; `qos_overrides.*` parameters are rclpy's standard QoS "
        "overrides.\n"
    ]
    with tempfile.TemporaryDirectory() as tmp, _ros():
        for executable, namespace, given in _starts(Path(tmp)):
            args = ["--ros-args", *[a for g in given for a in ("-p", g)]]
            node = NODE_CLASSES[executable](namespace=namespace, cli_args=args)
            try:
                sections.append(describe(node, [g.partition(":=")[0] for g in given]))
            finally:
                getattr(node, "close", lambda: None)()  # the nodes that own threads or files
                node.destroy_node()
    return "\n".join(sections)


def add_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--out", type=Path, default=PAGE, help=f"where to write (default {PAGE})")
    p.add_argument(
        "--check", action="store_true", help="write nothing; exit 1 if the page is not current"
    )


def run(args: argparse.Namespace) -> int:
    page = generate()
    if args.check:
        current = args.out.read_text() if args.out.exists() else ""
        if current != page:
            print(f"{args.out} is not current: run `muppet3d ros-docs`", file=sys.stderr)
            return 1
        print(f"{args.out} is current")
        return 0
    args.out.write_text(page)
    print(f"wrote {args.out}")
    return 0
