"""rclpy side of bag I/O: message classes by type name, recorded QoS <-> ``QoSProfile``.

Used by the bag player (offer what was recorded) and recorder (record what
publishers offer, and subscribe so that every publisher matches).
"""

from __future__ import annotations

import importlib

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from muppet3d_ros.bag.qos import STREAM_DEPTH, is_best_effort, is_latched

# rmw reports an infinite duration as the largest value; the bag stores "unspecified".
_INFINITE_NS = 2**63 - 1


def _qos_time(d: Duration) -> QosTime:
    ns = d.nanoseconds
    if ns <= 0 or ns >= _INFINITE_NS or ns // 1_000_000_000 >= 2**31 - 1:
        return QosTime(0, 0)
    return QosTime(*divmod(ns, 1_000_000_000))


def message_class(msgtype: str) -> type:
    """The rclpy message class of ``pkg/msg/Name`` (ImportError/AttributeError if missing)."""
    pkg, _, name = msgtype.rpartition("/")
    return getattr(importlib.import_module(pkg.replace("/", ".")), name)


def string_list(value: list[str] | None) -> list[str]:
    """A string-list parameter without empty entries (``[""]`` stands for an empty list in YAML)."""
    return [v for v in value or [] if v]


def playback_profile(recorded: list[Qos], depth: int = STREAM_DEPTH) -> QoSProfile:
    """The profile a player offers for a topic recorded with these publisher profiles.

    transient_local when any recorded publisher was latched; best_effort when
    any was best_effort (a reliable offer would still match reliable
    subscribers, but a best-effort stream is replayed as it was).
    """
    latched = is_latched(recorded)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=max(depth, max((q.depth for q in recorded), default=1)),
        reliability=ReliabilityPolicy.BEST_EFFORT
        if is_best_effort(recorded)
        else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def subscription_profile(offered: list[QoSProfile], depth: int) -> QoSProfile:
    """A subscription profile that matches every one of these publisher offers.

    Reliable only when all publishers are reliable, transient_local only when
    all are (a transient_local request does not match a volatile offer).
    """
    reliable = bool(offered) and all(q.reliability == ReliabilityPolicy.RELIABLE for q in offered)
    latched = bool(offered) and all(
        q.durability == DurabilityPolicy.TRANSIENT_LOCAL for q in offered
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def to_bag_qos(profile: QoSProfile) -> Qos:
    """A publisher's offered rclpy profile as rosbag2 records it (policy names are shared)."""
    return Qos(
        history=QosHistory[profile.history.name],
        depth=int(profile.depth),
        reliability=QosReliability[profile.reliability.name],
        durability=QosDurability[profile.durability.name],
        deadline=_qos_time(profile.deadline),
        lifespan=_qos_time(profile.lifespan),
        liveliness=QosLiveliness[profile.liveliness.name],
        liveliness_lease_duration=_qos_time(profile.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
    )
