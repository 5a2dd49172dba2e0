"""A node's /diagnostics: counters, rates, latencies, per-input health."""

from __future__ import annotations

import collections
import time
from collections.abc import Callable

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rclpy.node import Node

# An input silent this long after its last message (or the start) is WARN (s).
STALE_INPUT_S = 3.0


# Topics every node has, left out of the per-topic match counts.
INFRASTRUCTURE_TOPICS = frozenset({"/diagnostics", "/rosout", "/parameter_events"})


class Diagnostics:
    """Counters, rates and latencies of one node, published on ``/diagnostics`` once a period.

    Counter names carry their reason (``rejected/nan_box``, ``dropped/stale``) so
    a drop is never silent. Rates are events per second over the last period;
    latencies are median and p99 over the last ``window`` samples. Every data
    topic also reports how many endpoints it is matched with
    (``publishers/<input topic>``, ``subscribers/<output topic>``): a 0 says why
    nothing arrives, or that nobody listens.
    """

    def __init__(
        self,
        node: Node,
        period_s: float = 1.0,
        window: int = 300,
        task: str = "status",
        stale_after_s: float = STALE_INPUT_S,
    ) -> None:
        self._node = node
        self._name = node.get_fully_qualified_name()
        self._task = task
        # diagnostic_updater names the device; a node in a camera's namespace serves it.
        self.hardware_id = node.get_namespace().strip("/").split("/")[-1] or node.get_name()
        self._stale_after_s = stale_after_s
        self._started = time.monotonic()
        self._inputs: dict[str, float | None] = {}
        self._tasks: dict[str, tuple[bytes, str, str]] = {}
        self.counters: collections.Counter[str] = collections.Counter()
        self.values: dict[str, str] = {}
        self._events: collections.Counter[str] = collections.Counter()
        self._latency: dict[str, collections.deque[float]] = {}
        self._window = window
        self._level = DiagnosticStatus.OK
        self._message = "ok"
        self._last = time.monotonic()
        self._refreshers: list[Callable[[], None]] = []
        self._pub = node.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self._timer = node.create_timer(period_s, self.publish)

    def refresh_with(self, update: Callable[[], None]) -> None:
        """Call ``update`` before each publication: figures that are costly to keep current."""
        self._refreshers.append(update)

    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] += n

    def tick(self, key: str) -> None:
        """Count an event whose rate is reported (``<key>_hz``) as well as its total."""
        self._events[key] += 1
        self.counters[key] += 1

    def latency(self, key: str, seconds: float) -> None:
        self._latency.setdefault(key, collections.deque(maxlen=self._window)).append(seconds)

    def set(self, key: str, value: object) -> None:
        self.values[key] = str(value)

    def status(self, level: bytes, message: str) -> None:
        """Set the health level (``DiagnosticStatus.OK/WARN/ERROR/STALE``) and its reason."""
        self._level, self._message = level, message

    def task(self, name: str, level: bytes, message: str, hardware_id: str = "") -> None:
        """Set another status of this node, published as ``<node>: <name>``."""
        self._tasks[name] = (level, message, hardware_id or self.hardware_id)

    def watch(self, topic: str) -> None:
        """Report input ``topic`` (resolved) as its own status: WARN with no publisher or data."""
        self._inputs.setdefault(topic, None)

    def received(self, topic: str) -> None:
        self._inputs[topic] = time.monotonic()

    def _input_statuses(self, now: float) -> list[DiagnosticStatus]:
        out = []
        for topic, last in sorted(self._inputs.items()):
            publishers = self._node.count_publishers(topic)
            silent = now - (self._started if last is None else last)
            if publishers == 0:
                level, message = DiagnosticStatus.WARN, "no publisher"
            elif silent > self._stale_after_s:
                level, message = DiagnosticStatus.WARN, f"no data for {silent:.1f} s"
            else:
                level, message = DiagnosticStatus.OK, "receiving"
            parts = topic.strip("/").split("/")
            # /<cam>/... topics come from that camera; others from this node's device.
            device = parts[0] if len(parts) > 1 and parts[0] != "muppet3d" else self.hardware_id
            values = [
                KeyValue(key="publishers", value=str(publishers)),
                KeyValue(key="silent_s", value=f"{silent:.2f}"),
            ]
            out.append(
                DiagnosticStatus(
                    level=level,
                    name=f"{self._name}: input {topic}",
                    message=message,
                    hardware_id=device,
                    values=values,
                )
            )
        return out

    def snapshot(self) -> dict[str, str]:
        """All figures as strings, as they are published."""
        now = time.monotonic()
        elapsed = max(now - self._last, 1e-9)
        out = {k: str(v) for k, v in sorted(self.counters.items())}
        for key, n in sorted(self._events.items()):
            out[f"{key}_hz"] = f"{n / elapsed:.2f}"
        for key, samples in sorted(self._latency.items()):
            if samples:
                arr = np.asarray(samples) * 1e3
                out[f"{key}_ms_median"] = f"{np.median(arr):.2f}"
                out[f"{key}_ms_p99"] = f"{np.percentile(arr, 99):.2f}"
        for sub in self._node.subscriptions:
            if sub.topic_name not in INFRASTRUCTURE_TOPICS:
                out[f"publishers{sub.topic_name}"] = str(sub.get_publisher_count())
        for pub in self._node.publishers:
            if pub.topic_name not in INFRASTRUCTURE_TOPICS:
                out[f"subscribers{pub.topic_name}"] = str(pub.get_subscription_count())
        out.update(self.values)
        return out

    def publish(self) -> None:
        for update in self._refreshers:
            update()
        values = self.snapshot()
        self._events.clear()
        self._last = time.monotonic()
        msg = DiagnosticArray()
        msg.header.stamp = self._node.get_clock().now().to_msg()
        # Named "<node>: <task>" with a hardware id, as diagnostic_updater does.
        msg.status = [
            DiagnosticStatus(
                level=self._level,
                name=f"{self._name}: {self._task}",
                message=self._message,
                hardware_id=self.hardware_id,
                values=[KeyValue(key=k, value=v) for k, v in values.items()],
            ),
            *(
                DiagnosticStatus(
                    level=level, name=f"{self._name}: {name}", message=text, hardware_id=hw
                )
                for name, (level, text, hw) in sorted(self._tasks.items())
            ),
            *self._input_statuses(time.monotonic()),
        ]
        self._pub.publish(msg)
