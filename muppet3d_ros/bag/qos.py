"""QoS profiles as rosbag2 records them in ``offered_qos_profiles`` (metadata version 9).

Latched topics (calibration, identity tables) are offered transient_local +
reliable with depth 1, so a late subscriber or ``ros2 bag play`` still gets
the last value; everything else reliable + volatile.
"""

from __future__ import annotations

from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

# rmw's "unspecified" duration: the middleware default (infinite deadline and lifespan).
_UNSPECIFIED = QosTime(0, 0)
STREAM_DEPTH = 10


def make_qos(*, latched: bool, depth: int | None = None) -> Qos:
    """The profile a publisher of a latched or a streamed topic offers."""
    return Qos(
        history=QosHistory.KEEP_LAST,
        depth=(1 if latched else STREAM_DEPTH) if depth is None else depth,
        reliability=QosReliability.RELIABLE,
        durability=QosDurability.TRANSIENT_LOCAL if latched else QosDurability.VOLATILE,
        deadline=_UNSPECIFIED,
        lifespan=_UNSPECIFIED,
        liveliness=QosLiveliness.AUTOMATIC,
        liveliness_lease_duration=_UNSPECIFIED,
        avoid_ros_namespace_conventions=False,
    )


def is_latched(profiles: list[Qos]) -> bool:
    """True when any recorded publisher offered transient_local durability."""
    return any(p.durability == QosDurability.TRANSIENT_LOCAL for p in profiles)


def is_best_effort(profiles: list[Qos]) -> bool:
    """True when a recorded publisher offered best_effort (a reliable offer would not match)."""
    return any(p.reliability == QosReliability.BEST_EFFORT for p in profiles)
