"""Topics every node shares: the shed-captures topic, subscriptions that count gaps, stamps."""

from __future__ import annotations

import time
from collections.abc import Callable

from builtin_interfaces.msg import Time
from rclpy.node import Node
from rclpy.qos import (
    QoSProfile,
)

from .. import messages
from .diagnostics import Diagnostics
from .qos import QOS_OVERRIDES, qos_events

#: Where pose nodes announce the captures they shed and the fusion and the paced
#: player listen: absolute, so that pose nodes in camera namespaces reach them.
FRAMES_SHED_TOPIC = "/muppet3d/frames_shed"


class SequenceGaps:
    """Messages a subscription never got, told by the publisher's sequence numbers.

    DDS numbers each publisher's messages. A jump means messages overwritten in
    the subscription's KEEP_LAST queue (the node was too slow for its
    ``queue_depth``) or lost on a best-effort link. A number at or below the last
    one is a new publisher (a restarted node), from which counting starts again;
    so the count is meant for topics with one publisher, as every camera topic here.
    """

    def __init__(self) -> None:
        self._last: int | None = None

    def missed(self, sequence_number: int | None) -> int:
        """Messages skipped before this one (0 where the middleware gives no numbers)."""
        if not sequence_number:
            return 0
        last, self._last = self._last, sequence_number
        if last is None or sequence_number <= last:
            return 0
        return sequence_number - last - 1


def subscribe(
    node: Node,
    msg_type: type,
    topic: str,
    callback: Callable[..., None],
    qos: QoSProfile,
    fix: str = "",
    diagnostics: Diagnostics | None = None,
    waited: bool = False,
) -> object:
    """``node.create_subscription`` with :func:`qos_events` for the same topic and profile.

    With ``diagnostics``, messages the subscription never received
    (:class:`SequenceGaps`) are counted as ``not_received/<topic>``, and the
    topic gets its own status, WARN while it has no publisher or no data
    (:meth:`Diagnostics.watch`). With ``waited``, the callback gets a second
    argument, :func:`queue_wait_ns` of the message.
    """
    events = qos_events(node, topic, qos, fix)
    gaps = SequenceGaps()
    key = f"not_received/{topic.lstrip('/')}"
    resolved = node.resolve_topic_name(topic)
    if diagnostics is not None:
        diagnostics.watch(resolved)

    def handle(msg: object, info: dict) -> None:
        if diagnostics is not None:
            missed = gaps.missed(info.get("publication_sequence_number"))
            if missed:
                diagnostics.count(key, missed)
            diagnostics.received(resolved)
        if waited:
            callback(msg, queue_wait_ns(info))
        else:
            callback(msg)

    return node.create_subscription(
        msg_type, topic, handle, qos, event_callbacks=events, qos_overriding_options=QOS_OVERRIDES
    )


def queue_wait_ns(info: dict) -> int:
    """How long a message waited in this process between the middleware receiving it
    and its callback: the node's own backlog, which is not upstream latency.

    The reception stamp is the system clock's (rmw); 0 where the middleware gives none.
    """
    received = info.get("received_timestamp") or 0
    return max(0, time.time_ns() - received) if received > 0 else 0


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds as rclpy's ``builtin_interfaces/Time``."""
    return messages.ns_to_stamp(ns, Time)
