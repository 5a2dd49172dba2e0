"""QoS of the nodes' links: parameters, rclpy's overrides, latched topics, mismatch warnings."""

from __future__ import annotations

from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.qos_overriding_options import QoSOverridingOptions

from .diagnostics import Diagnostics
from .lifecycle import StartupError

#: rclpy's standard QoS parameters (``qos_overrides.<topic>.subscription.reliability``,
#: ``...publisher.depth``, ...) on the graph's data links, applied over the profile
#: a node asks for (ROS 2's "QoS overrides" convention, as rosbag2 and ros2 topic honour).
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()


RELIABILITY_CHOICES = ("reliable", "best_effort", "sensor_data")


def qos_from_params(
    node: Node,
    name: str,
    default: str = "reliable",
    depth: int = 10,
    transient_local: bool = False,
) -> QoSProfile:
    """The QoS for topic ``name``, with its reliability taken from parameter ``<name>_reliability``.

    ``sensor_data`` selects ROS's sensor-data profile (best effort, keep last
    ``depth``). Mismatched QoS silently drops messages, so the choice is logged.
    """
    param = f"{name}_reliability"
    # The QoS of an endpoint is fixed once it exists.
    descriptor = ParameterDescriptor(
        description=f"QoS reliability of {name}: one of {RELIABILITY_CHOICES}", read_only=True
    )
    value = node.declare_parameter(param, default, descriptor).value
    if value not in RELIABILITY_CHOICES:
        raise StartupError(
            f"parameter {param}={value!r} of node {node.get_fully_qualified_name()} is not one of "
            f"{RELIABILITY_CHOICES}; set it with -p {param}:=reliable"
        )
    if value == "sensor_data":
        reliability = qos_profile_sensor_data.reliability
    elif value == "reliable":
        reliability = ReliabilityPolicy.RELIABLE
    else:
        reliability = ReliabilityPolicy.BEST_EFFORT
    durability = DurabilityPolicy.TRANSIENT_LOCAL if transient_local else DurabilityPolicy.VOLATILE
    qos = QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability
    )
    node.get_logger().info(
        f"QoS {name}: reliability={reliability.name.lower()} "
        f"durability={durability.name.lower()} depth={depth}"
    )
    return qos


def describe_qos(qos: QoSProfile) -> str:
    """``reliability=..., durability=..., depth=...`` of a profile, for log lines."""
    return (
        f"reliability={qos.reliability.name.lower()}, "
        f"durability={qos.durability.name.lower()}, depth={qos.depth}"
    )


def qos_events(
    node: Node, topic: str, qos: QoSProfile, fix: str = ""
) -> SubscriptionEventCallbacks:
    """Event callbacks that say, when a publisher's QoS cannot reach a subscription, both sides.

    Mismatched QoS silently drops every message, so the warning names our
    profile, the offered profiles of the publishers on the topic, the policy
    that failed, and ``fix`` (e.g. which parameter to change). It is counted
    as ``qos/incompatible`` when the node has a :class:`Diagnostics` as ``diagnostics``.
    """

    def on_incompatible(event: QoSRequestedIncompatibleQoSInfo) -> None:
        name = node.resolve_topic_name(topic)
        offered = [
            describe_qos(info.qos_profile) for info in node.get_publishers_info_by_topic(name)
        ]
        policy = getattr(event.last_policy_kind, "name", str(event.last_policy_kind))
        node.get_logger().warning(
            f"incompatible QoS on {name}: this subscription requests {{{describe_qos(qos)}}}, "
            f"publishers offer {offered or ['(unknown)']}; failing policy {policy}; "
            f"no messages flow until one side changes. {fix}".rstrip()
        )
        diagnostics = getattr(node, "diagnostics", None)
        if isinstance(diagnostics, Diagnostics):
            diagnostics.count("qos/incompatible")

    return SubscriptionEventCallbacks(incompatible_qos=on_incompatible)


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local QoS: late subscribers get the last message (calibration)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )
