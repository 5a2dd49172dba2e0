"""What every node shares: start-up and shutdown, QoS parameters, diagnostics, stamps."""

from __future__ import annotations

import collections
import faulthandler
import os
import sys
import threading
import time
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.event_handler import QoSRequestedIncompatibleQoSInfo, SubscriptionEventCallbacks
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
    qos_profile_sensor_data,
)
from rclpy.qos_overriding_options import QoSOverridingOptions

from .. import messages
from ..core.keypoints import Skeleton, SkeletonError, load_skeleton, shipped_skeletons

#: Where pose nodes announce the captures they shed and the fusion and the paced
#: player listen: absolute, so that pose nodes in camera namespaces reach them.
FRAMES_SHED_TOPIC = "/muppet3d/frames_shed"

EXIT_STARTUP_ERROR = 2
#: rclpy's standard QoS parameters (``qos_overrides.<topic>.subscription.reliability``,
#: ``...publisher.depth``, ...) on the graph's data links, applied over the profile
#: a node asks for (ROS 2's "QoS overrides" convention, as rosbag2 and ros2 topic honour).
QOS_OVERRIDES = QoSOverridingOptions.with_default_policies()
# How long a node that cannot start waits for a /rosout listener to match, and
# then for its error to be delivered, before the process ends (s).
ROSOUT_LINGER_S = 1.0
ROSOUT_DELIVERY_S = 0.3
# Longer than a healthy teardown takes here (well under 1 s), shorter than a
# launch system's wait before it escalates to SIGTERM/SIGKILL (5 s each).
TEARDOWN_TIMEOUT_S = 4.0

RELIABILITY_CHOICES = ("reliable", "best_effort", "sensor_data")
# An input silent this long after its last message (or the start) is WARN (s).
STALE_INPUT_S = 3.0
# Topics every node has, left out of the per-topic match counts.
INFRASTRUCTURE_TOPICS = frozenset({"/diagnostics", "/rosout", "/parameter_events"})


class StartupError(RuntimeError):
    """A configuration problem found at start-up; the message says what to fix."""


def run(node_factory: Callable[[], Node | Sequence[Node]], args: list[str] | None = None) -> int:
    """Initialise rclpy, build the node(s), spin until SIGINT/SIGTERM, shut down cleanly.

    ``node_factory`` returns one node or several that share this process
    (``graph_node``); several spin on one executor, except those whose
    ``spins_alone`` attribute is true (a bag player that sleeps for accurate
    timing, a recorder writing to disk), which get an executor thread each.
    Returns the process exit code: 0 after a normal or signalled shutdown,
    :data:`EXIT_STARTUP_ERROR` when a node raised :class:`StartupError`.
    A node that holds resources (an open bag) releases them in ``close()``,
    which is called, in the order the nodes were built, before any is destroyed.
    """
    rclpy.init(args=args if args is not None else sys.argv)
    try:
        # Made before any node joins the graph, which is when supervisors start
        # sending signals: a SIGTERM that shuts the context down while an executor
        # is being built leaves a half-built one whose finaliser prints a traceback.
        # rclpy's global executor is shut down by the context's own shutdown, in the
        # thread that shuts the context down, never beside it.
        executor = rclpy.get_global_executor()
        built = node_factory()
    except StartupError as exc:
        _log_startup_error(exc)
        rclpy.try_shutdown()
        return EXIT_STARTUP_ERROR
    except (KeyboardInterrupt, ExternalShutdownException):
        # Asked to stop while still starting up: a normal stop, not a failure.
        rclpy.try_shutdown()
        return 0
    except Exception:
        # SIGTERM shuts the context down under a constructor still calling rcl,
        # which then fails: also a stop during start-up. Anything else is a bug.
        if not rclpy.ok():
            return 0
        raise
    nodes = [built] if isinstance(built, Node) else list(built)
    code = 0
    try:
        code = _spin(nodes, executor)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except SystemExit as exc:  # a node that finishes its job (a player at the end of a bag)
        code = int(exc.code or 0)
    except Exception:
        # rclpy's signal handler shuts the context down from another thread; one
        # that lands between two waits makes the executor's next wait set fail
        # ("the given context is not valid", a known rclpy race): a normal stop.
        if rclpy.ok():
            raise
    finally:
        for node in nodes:
            close = getattr(node, "close", None)
            if callable(close):
                close()
        watchdog = threading.Timer(TEARDOWN_TIMEOUT_S, _abandon_teardown, args=(code,))
        watchdog.daemon = True
        watchdog.start()
        # A native call that hangs holding the GIL starves the timer thread;
        # faulthandler's own thread still dumps the stacks and exits (code 1).
        faulthandler.dump_traceback_later(2 * TEARDOWN_TIMEOUT_S, exit=True)
        for node in nodes:
            node.destroy_node()
        rclpy.try_shutdown()
        faulthandler.cancel_dump_traceback_later()
        watchdog.cancel()
    return code


def _spin(nodes: list[Node], executor: SingleThreadedExecutor) -> int:
    """Spin ``nodes`` on ``executor`` until shutdown; a node ending its job raises SystemExit.

    Of several nodes, each whose ``spins_alone`` is true gets an executor thread of its own.
    """
    alone = [n for n in nodes if len(nodes) > 1 and getattr(n, "spins_alone", False)]
    shared = [n for n in nodes if n not in alone]
    executors = [SingleThreadedExecutor() for _ in alone]
    threads = [
        threading.Thread(target=_spin_alone, args=(n, ex), name=f"spin_{n.get_name()}")
        for n, ex in zip(alone, executors, strict=True)
    ]
    for thread in threads:
        thread.start()
    for node in shared:
        executor.add_node(node)
    try:
        executor.spin()
    finally:
        # Executor threads must end before the nodes are destroyed under them.
        for ex in executors:
            ex.shutdown(timeout_sec=TEARDOWN_TIMEOUT_S)
        for thread in threads:
            thread.join(timeout=TEARDOWN_TIMEOUT_S)
        for node in shared:
            executor.remove_node(node)
    return 0


def _spin_alone(node: Node, executor: SingleThreadedExecutor) -> None:
    """One node on its own executor thread; its SystemExit (end of its job) is handed to it."""
    executor.add_node(node)
    try:
        executor.spin()
    except SystemExit as exc:
        finished = getattr(node, "finished", None)
        if callable(finished):
            finished(int(exc.code or 0))
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        if rclpy.ok():
            raise


def _abandon_teardown(code: int) -> None:
    """Exit a node whose middleware teardown hangs, after everything it owns is closed.

    Destroying DDS entities can block (a reliable writer waiting on a reader
    that vanished in the same instant); a supervisor would then have to kill the
    node. Its own work is done by now, so it leaves with its exit code and a
    stack dump that shows where the middleware was stuck.
    """
    print(
        f"[WARN] middleware teardown did not finish within {TEARDOWN_TIMEOUT_S:.0f} s; "
        "exiting without it (everything the node owns is closed). Stacks:",
        file=sys.stderr,
        flush=True,
    )
    faulthandler.dump_traceback(all_threads=True)
    sys.stdout.flush()
    os._exit(code)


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


def _log_startup_error(exc: StartupError) -> None:
    """Log ``exc`` through the logger of the node that raised it, so that it reaches
    ``/rosout`` (rqt_console, a lab's log recorder) as well as the console.

    The node is the innermost ``self`` of the traceback that is a Node: it was
    being built, and its rcl node (with its /rosout publisher) still exists.
    """
    tb, node = exc.__traceback__, None
    while tb is not None:
        candidate = tb.tb_frame.f_locals.get("self")
        node = candidate if isinstance(candidate, Node) else node
        tb = tb.tb_next
    if node is None:
        print(f"[ERROR] {exc}", file=sys.stderr)
        return
    node.get_logger().error(str(exc))
    # /rosout is reliable and transient-local: a listener that matches before this
    # process ends still gets the message, one that matches after does not.
    deadline = time.monotonic() + ROSOUT_LINGER_S
    try:
        while not node.count_subscribers("/rosout") and time.monotonic() < deadline:
            time.sleep(0.05)
        if node.count_subscribers("/rosout"):
            time.sleep(ROSOUT_DELIVERY_S)
    except KeyboardInterrupt:
        pass  # asked to stop: the error is logged, the exit code still says it


def declare_fixed(node: Node, table: Sequence[tuple[str, Any, str]]) -> dict[str, Any]:
    """Declare ``(name, default, description)`` parameters, read-only; their values by name.

    A default of ``Parameter.Type.STRING_ARRAY`` declares a string list without one.
    """
    return {
        name: node.declare_parameter(
            name, default, ParameterDescriptor(description=text, read_only=True)
        ).value
        for name, default, text in table
    }


def served_cameras(node: Node) -> list[str]:
    """The read-only ``cameras`` parameter: camera namespaces a node serves.

    ``['']`` (the default) is the node's own namespace.
    """
    descriptor = ParameterDescriptor(
        read_only=True, description="camera namespaces to serve; [''] = this node's own"
    )
    cameras = node.declare_parameter("cameras", [""], descriptor).value
    return [c.strip("/") for c in cameras if c.strip("/")] or [""]


def skeleton_param(node: Node) -> Skeleton:
    """The read-only ``skeleton`` parameter: a shipped skeleton's name or a skeleton YAML path.

    Every keypoint array the node handles is in this skeleton's order; the
    default is the 3D-POP pigeon.
    """
    descriptor = ParameterDescriptor(
        read_only=True,
        description=f"keypoint layout: one of {shipped_skeletons()} or a skeleton YAML file",
    )
    value = node.declare_parameter("skeleton", "pigeon", descriptor).value
    try:
        skeleton = load_skeleton(value)
    except SkeletonError as exc:
        raise StartupError(
            f"parameter skeleton of node {node.get_fully_qualified_name()}: {exc}"
        ) from exc
    node.get_logger().info(
        f"skeleton {skeleton.name!r} ({skeleton.num_keypoints} keypoints, from {value!r})"
    )
    return skeleton


def latched_qos(depth: int = 1) -> QoSProfile:
    """Reliable, transient-local QoS: late subscribers get the last message (calibration)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=depth,
        reliability=ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL,
    )


def ns_to_stamp(ns: int) -> Time:
    """Integer nanoseconds as rclpy's ``builtin_interfaces/Time``."""
    return messages.ns_to_stamp(ns, Time)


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
