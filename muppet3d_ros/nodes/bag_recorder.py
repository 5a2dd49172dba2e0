"""bag_recorder: record topics to a rosbag2 MCAP bag (metadata v9), payloads untouched.

Parameters: ``output`` (bag directory to create; default ``bag_<date>_<time>``),
``topics`` (list; empty records every topic it discovers, re-scanning the graph
each ``discovery_period`` s), ``exclude`` (list), ``queue_depth``,
``max_bag_size`` (bytes) / ``max_bag_duration`` (s) to split into several
files of one bag (0: no split), ``counts_file`` (JSON summary; default
``<output>/counts.json``).

Messages are taken raw (no deserialisation) and logged at their receive time
on the node clock (sim time under ``use_sim_time``); header stamps inside the
payloads stay byte-identical. Each topic records its publishers' offered QoS
and the subscription matches them (transient_local when all publishers are
latched). SIGINT/SIGTERM closes the bag with every message received.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path
from typing import Any

from rclpy.node import Node
from rclpy.parameter import Parameter

from muppet3d_ros.bag.rclpy_interop import (
    message_class,
    string_list,
    subscription_profile,
    to_bag_qos,
)
from muppet3d_ros.bag.split_writer import SplitBagWriter
from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.nodes.diagnostics import Diagnostics
from muppet3d_ros.nodes.lifecycle import StartupError, run
from muppet3d_ros.nodes.params import declare_fixed

# The graph's own plumbing; recorded only when listed in ``topics`` explicitly.
_DEFAULT_EXCLUDE = ("/rosout", "/parameter_events")


_LIST = Parameter.Type.STRING_ARRAY
# (name, default, description) of the recorder's parameters (see the module docstring).
PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ("output", "", "bag directory to create; empty: bag_<date>_<time>"),
    ("topics", _LIST, "topics to record; empty: every topic discovered"),
    ("exclude", _LIST, "topics not to record; unset: /rosout and /parameter_events"),
    ("discovery_period", 1.0, "seconds between scans of the graph for new topics"),
    ("queue_depth", 1000, "subscription queue depth per topic"),
    ("max_bag_size", 0, "bytes per file before the bag splits; 0: one file"),
    ("max_bag_duration", 0.0, "seconds per file before the bag splits; 0: one file"),
    ("counts_file", "", "JSON summary of the messages per topic; empty: <output>/counts.json"),
)


class BagRecorder(Node):
    """Subscribes raw to topics and writes every message it receives to one bag."""

    # Disk writes stay off the executor of the nodes it records in a shared process.
    spins_alone = True

    def __init__(self, **node_options: Any) -> None:
        # node_options (namespace, cli_args, ...) place the node in a shared process.
        super().__init__("bag_recorder", **node_options)
        p = declare_fixed(self, PARAMETERS)
        output = Path(p["output"] or time.strftime("bag_%Y%m%d_%H%M%S"))
        self._wanted = string_list(p["topics"])
        exclude = p["exclude"]
        self._exclude = set(_DEFAULT_EXCLUDE if exclude is None else string_list(exclude))
        period = float(p["discovery_period"])
        self._depth = int(p["queue_depth"])
        max_size, max_duration = int(p["max_bag_size"]), float(p["max_bag_duration"])
        counts_file = p["counts_file"]
        self._counts_file = Path(counts_file) if counts_file else output / "counts.json"
        if output.exists():
            raise StartupError(f"output {output} exists already; choose a new -p output:=<dir>")
        if period <= 0 or self._depth <= 0 or max_size < 0 or max_duration < 0:
            raise StartupError(
                "discovery_period and queue_depth must be > 0, max_bag_size and "
                f"max_bag_duration >= 0 (got {period}, {self._depth}, {max_size}, {max_duration})"
            )
        self._typestore = make_typestore()
        self._writer = SplitBagWriter(
            output,
            self._typestore,
            max_bytes=max_size,
            max_duration_ns=round(max_duration * 1e9),
        )
        self._subs: dict[str, object] = {}
        self._warned: set[str] = set()
        self._diag = Diagnostics(self)
        self._closed = False
        self.get_logger().info(
            f"recording {self._wanted or 'all topics'} to {output}"
            + (f" (excluding {sorted(self._exclude)})" if self._exclude else "")
        )
        self._discover()
        self._timer = self.create_timer(period, self._discover)

    def _discover(self) -> None:
        """Subscribe to every wanted topic that has a publisher and is not recorded yet."""
        me = (self.get_name(), self.get_namespace())
        for topic, types in self.get_topic_names_and_types():
            if topic in self._subs or topic in self._exclude:
                continue
            if self._wanted and topic not in self._wanted:
                continue
            offered = [
                info.qos_profile
                for info in self.get_publishers_info_by_topic(topic)
                if (info.node_name, info.node_namespace) != me
            ]
            if not offered:
                continue
            msgtype = types[0]
            if len(types) > 1:
                self._warn_once(topic, f"{topic} has several types {types}; recording {msgtype}")
            if msgtype not in self._typestore.fielddefs:
                self._warn_once(topic, f"{topic}: type {msgtype} unknown to the typestore; skipped")
                self._diag.count("skipped/unknown_type")
                continue
            try:
                cls = message_class(msgtype)
            except (ImportError, AttributeError):
                self._warn_once(topic, f"{topic}: type {msgtype} not importable; skipped")
                self._diag.count("skipped/not_importable")
                continue
            qos = subscription_profile(offered, self._depth)
            self._writer.add_topic(topic, msgtype, qos=[to_bag_qos(q) for q in offered])
            self._subs[topic] = self.create_subscription(
                cls, topic, lambda data, t=topic: self._on_message(t, data), qos, raw=True
            )
            self.get_logger().info(
                f"record {topic} [{msgtype}] reliability={qos.reliability.name.lower()} "
                f"durability={qos.durability.name.lower()} depth={qos.depth}"
            )

    def _warn_once(self, key: str, text: str) -> None:
        if key not in self._warned:
            self._warned.add(key)
            self.get_logger().warn(text)

    def _on_message(self, topic: str, data: bytes) -> None:
        self._writer.write_raw(topic, self.get_clock().now().nanoseconds, data)
        self._diag.tick("recorded")

    def _drain(self) -> None:
        """Write what DDS already delivered but the executor did not hand over yet."""
        for topic, sub in self._subs.items():
            try:
                with sub.handle:
                    while (taken := sub.handle.take_message(sub.msg_type, sub.raw)) is not None:
                        self._on_message(topic, taken[0])
            except Exception as exc:  # a failed late take must not keep the bag from closing
                self.get_logger().warn(f"{topic}: could not drain pending messages: {exc}")

    def close(self) -> None:
        """Take pending messages, close the bag, print and save per-topic counts."""
        if self._closed:
            return
        self._closed = True
        self._drain()
        self._writer.close()
        counts = dict(sorted(self._writer.counts.items()))
        summary = {
            "bag": str(self._writer.path),
            "files": self._writer.files,
            "total": sum(counts.values()),
            "topics": counts,
        }
        self._counts_file.parent.mkdir(parents=True, exist_ok=True)
        self._counts_file.write_text(json.dumps(summary, indent=2) + "\n", encoding="utf-8")
        lines = [f"[bag_recorder] {summary['total']} messages in {self._writer.path}"]
        lines += [f"  {topic}: {n}" for topic, n in counts.items()]
        print("\n".join(lines), file=sys.stderr, flush=True)


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(run(BagRecorder, args))


if __name__ == "__main__":
    main()
