"""Hand Python objects from one node to another node of the same process.

rclpy has no intra-process transport: a message between two nodes of one
process is converted to C, serialised, passed through DDS, deserialised and
converted back. Nodes sharing a process (``graph_node``) hand their numpy
results over with a :class:`LocalLink` instead. The receiving work runs on the
receiver's executor (a guard condition wakes it), so a node's callbacks never
run on two threads at once, whichever thread sends.
"""

from __future__ import annotations

import collections
import threading
import time
from collections.abc import Callable
from typing import Any

from rclpy.node import Node
from rclpy.publisher import Publisher
from rclpy.subscription import Subscription
from std_msgs.msg import Header

from ..core.detections import Detections
from .convert import detections_to_msg
from .diagnostics import Diagnostics

# Items waiting for the receiver; beyond this the oldest is dropped and counted.
MAX_QUEUED = 64


class LocalLink:
    """A bounded queue into ``node``'s executor: ``send`` from any thread, ``callback`` there.

    It replaces the subscription ``replaces`` (destroyed, so nothing arrives
    twice). With ``waited``, ``callback`` also gets how long (ns) the item waited
    in the queue, as :func:`~.common.subscribe` gives it. The node's diagnostics
    report the sender in this process as that topic's publisher
    (``publishers<topic>``: 1), so whoever waits until the node's inputs are
    matched (the bag player's ``wait_for_nodes``, the demo) sees this one matched.
    """

    def __init__(
        self,
        node: Node,
        replaces: Subscription,
        callback: Callable[[Any], None],
        diagnostics: Diagnostics,
        waited: bool = False,
    ) -> None:
        topic = replaces.topic_name
        node.destroy_subscription(replaces)
        diagnostics.set(f"publishers{topic}", 1)
        self._queue: collections.deque[tuple[Any, int]] = collections.deque()
        self._lock = threading.Lock()
        self._callback = callback
        self._waited = waited
        self._diagnostics = diagnostics
        self._guard = node.create_guard_condition(self._drain)

    def send(self, item: Any) -> None:
        with self._lock:
            if len(self._queue) >= MAX_QUEUED:
                self._queue.popleft()
                self._diagnostics.count("dropped/local_queue_full")
            self._queue.append((item, time.monotonic_ns()))
        self._guard.trigger()

    def _drain(self) -> None:
        while True:
            with self._lock:
                if not self._queue:
                    return
                item, sent_ns = self._queue.popleft()
            if self._waited:
                self._callback(item, time.monotonic_ns() - sent_ns)
            else:
                self._callback(item)


def deliver(
    pub: Publisher,
    det: Detections,
    header: Header,
    sink: Callable[[Detections, Header], None] | None,
) -> None:
    """``det`` to a node of this process (``sink``), and on DDS while anything subscribes.

    Converting to a message costs more than the model's share of a small
    image, so it is skipped while nobody listens over DDS.
    """
    if pub.get_subscription_count():
        pub.publish(detections_to_msg(det, header))
    if sink is not None:
        sink(det, header)
