"""bag_player: replay a rosbag2 bag with its original timing, QoS and CDR payloads.

Parameters: ``bag`` (path), ``rate`` (speed factor), ``loop``, ``start_offset``
(s), ``topics`` / ``exclude`` (lists), ``remap`` (``"from:=to"`` list; quote
each entry on the command line: ``-p "remap:=['/a:=/b']"``),
``publish_clock`` (``/clock`` for ``use_sim_time`` nodes), ``wait_for_subscribers``
(matched subscriptions each non-latched topic waits for, at most
``wait_timeout`` s, so discovery does not eat the first messages),
``wait_for_nodes`` (names of our nodes, such as ``/pose_node``: the player also
waits until each reports on ``/diagnostics`` a matched publisher for every
played topic it reads, latched ones included; a link matches at its two ends
at different times, a best-effort image sent before the reader's end has
matched is lost, and a fusion node without the calibration drops the tracks
that reach it).
Payloads are published as recorded, never deserialised. Exits 0 at the end
of the bag (unless looping), 2 on a bad bag or parameter.

``paced`` (for offline evaluation, whatever the machine's speed): the player
keeps at most ``max_in_flight`` frame sets (camera messages of one capture,
grouped by header stamp) ahead of the graph's output, which it watches on
``pace_topic`` (``muppet3d/poses`` in its namespace; a pose message of stamp S, or a shed
announcement on ``/muppet3d/frames_shed``, acknowledges every set up to S).
Recorded timing still applies when the graph keeps up; when it does not, the
player waits instead of the graph shedding load, at most ``pace_timeout``
seconds per set (a set the graph drops never blocks it for longer). At the end
it waits for the last sets, so its exit means the graph has drained.
"""

from __future__ import annotations

import sys
import time
from typing import Any

from diagnostic_msgs.msg import DiagnosticArray
from rclpy.duration import Duration
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import DurabilityPolicy, QoSProfile
from rosgraph_msgs.msg import Clock
from std_msgs.msg import Header

from muppet3d_ros.bag.pacing import STAMPED_FRAME_TYPES, Pacer, header_stamp_ns
from muppet3d_ros.bag.playback import Timeline, latched_before, parse_remaps
from muppet3d_ros.bag.qos import is_latched
from muppet3d_ros.bag.rclpy_interop import message_class, playback_profile, string_list
from muppet3d_ros.bag.reader import BagError, BagMessage, BagReader
from muppet3d_ros.msg import AnimalPose3DArray
from muppet3d_ros.nodes.diagnostics import Diagnostics
from muppet3d_ros.nodes.lifecycle import StartupError, run
from muppet3d_ros.nodes.params import declare_fixed
from muppet3d_ros.nodes.topics import FRAMES_SHED_TOPIC, ns_to_stamp

_LIST = Parameter.Type.STRING_ARRAY
# (name, default, description) of the player's parameters (see the module docstring).
PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ("bag", "", "rosbag2 directory or .mcap file"),
    ("rate", 1.0, "speed factor of the recorded timing"),
    ("loop", False, "start again at the end"),
    ("start_offset", 0.0, "seconds of the bag skipped at the start"),
    ("topics", _LIST, "topics to play; empty: all"),
    ("exclude", _LIST, "topics not to play"),
    ("remap", _LIST, "'from:=to' entries: play a recorded topic under another name"),
    ("publish_clock", False, "publish /clock, for use_sim_time nodes"),
    ("wait_for_subscribers", 0, "matched subscriptions each non-latched topic waits for"),
    ("wait_timeout", 10.0, "longest wait (s) for those subscriptions and nodes"),
    ("wait_for_nodes", _LIST, "nodes whose diagnostics must show every played topic matched"),
    ("paced", False, "keep at most max_in_flight frame sets ahead of the graph's output"),
    ("max_in_flight", 2, "frame sets played ahead of the output while paced"),
    ("pace_topic", "muppet3d/poses", "the output that acknowledges frame sets while paced"),
    ("pace_timeout", 5.0, "longest wait (s) for one frame set's acknowledgement"),
)

# Each timer callback publishes what falls due within this window, sleeping
# between messages for accurate timing, then returns so signals are handled.
_HORIZON_S = 0.02
_PROGRESS_PERIOD_S = 1.0
_ACK_TIMEOUT_S = 5.0


class BagPlayer(Node):
    """Publishes a bag's raw messages on their recorded topics at their recorded times."""

    # Its timer sleeps until each message is due: in a shared process it gets its own thread.
    spins_alone = True

    def __init__(self, **node_options: Any) -> None:
        # node_options (namespace, cli_args, ...) place the node in a shared process.
        super().__init__("bag_player", **node_options)
        p = declare_fixed(self, PARAMETERS)
        bag, rate, offset = p["bag"], float(p["rate"]), float(p["start_offset"])
        include, exclude = string_list(p["topics"]), string_list(p["exclude"])
        self._loop = bool(p["loop"])
        self._publish_clock = bool(p["publish_clock"])
        self._wait_n = int(p["wait_for_subscribers"])
        self._wait_timeout = float(p["wait_timeout"])
        self._reports: dict[str, dict[str, str] | None] = dict.fromkeys(
            string_list(p["wait_for_nodes"])
        )
        if not bag:
            raise StartupError("parameter 'bag' is empty; pass -p bag:=<rosbag2 dir or .mcap>")
        try:
            self._reader = BagReader(bag)
            self._topics = self._reader.select(include, exclude)
            self._timeline = Timeline.for_bag(self._reader, offset, rate)
            remaps = parse_remaps(string_list(p["remap"]))
        except (BagError, ValueError) as exc:
            raise StartupError(str(exc)) from exc
        if not self._topics:
            raise StartupError(
                f"no topics to play from {bag} (topics={include}, exclude={exclude})"
            )
        skipped = self._create_publishers(bag, remaps)
        self._latched = [t for t in self._topics if is_latched(self._reader.topics[t].qos)]
        self._clock_pub = (
            self.create_publisher(Clock, "/clock", 10) if self._publish_clock else None
        )
        # Latched ones too: a node that has not matched the calibration yet drops what it fuses.
        self._played_as = {remaps.get(t, t) for t in self._topics}
        if self._reports:
            self.create_subscription(DiagnosticArray, "/diagnostics", self._on_diagnostics, 50)
        self._diag = Diagnostics(self)
        self._pacer: Pacer | None = None
        if p["paced"]:
            self._setup_pacing(int(p["max_in_flight"]), p["pace_topic"], float(p["pace_timeout"]))
        if skipped:
            self._diag.set("skipped_topics/uninstalled_type", ",".join(skipped))
        self._count = 0
        self._loops = 0
        self._wait_until = time.monotonic() + self._wait_timeout
        self._started = False
        self._pending: BagMessage | None = None
        self._messages = iter(())
        self._t0 = 0.0
        self._blocked_since: float | None = None
        self._last_progress = 0.0
        self._timer = self.create_timer(_HORIZON_S / 2, self._tick)

    def _create_publishers(self, bag: str, remaps: dict[str, str]) -> list[str]:
        """A publisher per selected topic with its recorded QoS; the topics skipped back."""
        self._pubs: dict[str, Any] = {}
        skipped = []
        for topic in self._topics:
            info = self._reader.topics[topic]
            try:
                cls = message_class(info.msgtype)
            except (ImportError, AttributeError) as exc:
                # One topic of an uninstalled type (tf2_msgs where only the rclpy
                # wheels are installed) must not keep the rest of the bag from playing.
                self.get_logger().warning(
                    f"not playing {topic}: message type {info.msgtype} is not installed "
                    f"({exc}); install its package, or add {topic} to 'exclude' to silence this"
                )
                skipped.append(topic)
                continue
            qos = playback_profile(info.qos)
            self._pubs[topic] = self.create_publisher(cls, remaps.get(topic, topic), qos)
            self.get_logger().info(
                f"play {topic} -> {remaps.get(topic, topic)} [{info.msgtype}] "
                f"{info.message_count} msgs, reliability={qos.reliability.name.lower()} "
                f"durability={qos.durability.name.lower()}"
            )
        self._topics = [t for t in self._topics if t not in skipped]
        if not self._topics:
            raise StartupError(
                f"none of the selected topics of {bag} has an installed message type: {skipped}"
            )
        return skipped

    def _setup_pacing(self, max_in_flight: int, pace_topic: str, pace_timeout: float) -> None:
        try:
            self._pacer = Pacer(max_in_flight, round(pace_timeout * 1e9))
        except ValueError as exc:
            raise StartupError(f"bag_player parameters: {exc}") from exc
        self._paced_topics = {
            t for t in self._topics if self._reader.topics[t].msgtype in STAMPED_FRAME_TYPES
        }
        for topic, cls in ((pace_topic, AnimalPose3DArray), (FRAMES_SHED_TOPIC, Header)):
            self.create_subscription(cls, topic, self._on_ack, QoSProfile(depth=100), raw=True)
        self.get_logger().info(
            f"paced: at most {max_in_flight} frame sets of {sorted(self._paced_topics)} "
            f"ahead of {pace_topic}"
        )

    def _on_diagnostics(self, msg: DiagnosticArray) -> None:
        for status in msg.status:
            node = status.name.partition(": ")[0]
            if node in self._reports:
                # Only the status carrying the counters has the publishers/<topic> keys.
                reported = {kv.key: kv.value for kv in status.values}
                if any(k.startswith("publishers/") for k in reported):
                    self._reports[node] = reported

    def _unmatched_readers(self) -> list[str]:
        """``node: topic`` for each wanted node not yet matched with a played topic it reads."""
        short = []
        for node, reported in self._reports.items():
            if reported is None:
                short.append(f"{node}: no diagnostics yet")
                continue
            short += [
                f"{node}: {key.removeprefix('publishers')}"
                for key, value in reported.items()
                if key.removeprefix("publishers") in self._played_as and int(value or 0) < 1
            ]
        return short

    def _ready(self) -> bool:
        """True once every non-latched topic has its wanted subscriptions, or on timeout."""
        short = [
            topic
            for topic, pub in self._pubs.items()
            if pub.qos_profile.durability != DurabilityPolicy.TRANSIENT_LOCAL
            and pub.get_subscription_count() < self._wait_n
        ]
        short += self._unmatched_readers()
        if not short:
            return True
        if time.monotonic() >= self._wait_until:
            self.get_logger().warn(
                f"wait_for_subscribers={self._wait_n}, wait_for_nodes={list(self._reports)}: "
                f"timed out after {self._wait_timeout} s waiting on {short}; playing anyway"
            )
            self._diag.count("wait/timed_out")
            return True
        return False

    def _start_pass(self) -> None:
        """Start (or restart, when looping) playback from the timeline's beginning."""
        begin = self._timeline.begin_ns
        for msg in latched_before(self._reader, self._latched, begin):
            self._publish(msg)
        self._messages = self._reader.messages(self._topics, start_ns=begin)
        self._pending = next(self._messages, None)
        self._t0 = time.monotonic()

    def _publish(self, msg: BagMessage) -> None:
        if self._clock_pub is not None:
            self._clock_pub.publish(Clock(clock=ns_to_stamp(msg.stamp_ns)))
        self._pubs[msg.topic].publish(msg.data)
        self._count += 1
        self._diag.tick("published")

    def _tick(self) -> None:
        if not self._started:
            if not self._ready():
                return
            self._started = True
            self._start_pass()
        if self._blocked_since is not None:
            if self._pacer.blocked(time.monotonic_ns()):
                return
            # Recorded timing resumes from here: the wait is not made up for.
            self._t0 += self._pacer.resumed(time.monotonic() - self._blocked_since)
            self._blocked_since = None
        horizon = time.monotonic() + _HORIZON_S
        while self._pending is not None:
            if self._pacer is not None and self._pending.topic in self._paced_topics:
                stamp = header_stamp_ns(self._pending.data)
                if self._pacer.starts_set(stamp) and self._pacer.blocked(time.monotonic_ns()):
                    self._blocked_since = time.monotonic()
                    return
                self._pacer.sent(stamp, time.monotonic_ns())
            due = self._t0 + self._timeline.due_s(self._pending.stamp_ns)
            now = time.monotonic()
            if due > horizon:
                break
            if due > now:
                time.sleep(due - now)
            if not self.context.ok():  # SIGINT/SIGTERM arrived during the sleep
                return
            self._publish(self._pending)
            self._pending = next(self._messages, None)
        elapsed = time.monotonic() - self._t0
        if self._clock_pub is not None and self._pending is not None:
            stamp = min(self._timeline.bag_time_ns(elapsed), self._pending.stamp_ns)
            self._clock_pub.publish(Clock(clock=ns_to_stamp(stamp)))
        self._progress(elapsed)
        if self._pending is None and not (
            self._pacer is not None and self._pacer.draining(time.monotonic_ns())
        ):
            self._end_of_bag()

    def _on_ack(self, data: bytes) -> None:
        if self._pacer is not None:
            self._pacer.acknowledged(header_stamp_ns(data), time.monotonic_ns())

    def _progress(self, elapsed: float, final: bool = False) -> None:
        now = time.monotonic()
        if not final and now - self._last_progress < _PROGRESS_PERIOD_S:
            return
        self._last_progress = now
        total = self._timeline.duration_s
        played = min(elapsed * self._timeline.rate, total)
        pct = 100.0 if total == 0 else 100.0 * played / total
        end = "\n" if final or not sys.stderr.isatty() else "\r"
        loop = f" loop {self._loops + 1}" if self._loop else ""
        sys.stderr.write(
            f"[bag_player] {played:8.2f} / {total:.2f} s {pct:5.1f}% {self._count} msgs{loop}{end}"
        )
        sys.stderr.flush()

    def _end_of_bag(self) -> None:
        if self._loop:
            self._loops += 1
            self._diag.count("loops")
            self._start_pass()
            return
        self._progress(time.monotonic() - self._t0, final=True)
        if self._pacer is not None:
            self._diag.set("pace/timeouts", self._pacer.timeouts)
            self.get_logger().info(
                f"paced: {self._pacer.sets} frame sets, waited {self._pacer.waited_s:.1f} s "
                f"for the graph, {self._pacer.timeouts} pace timeouts"
            )
        # Reliable subscribers get everything before the publishers go away.
        for topic, pub in self._pubs.items():
            if not pub.wait_for_all_acked(Duration(seconds=_ACK_TIMEOUT_S)):
                self.get_logger().warn(f"{topic}: not all messages acknowledged at exit")
        self.get_logger().info(f"played {self._count} messages from {self._reader.path}")
        raise SystemExit(0)

    def close(self) -> None:
        """Release the bag."""
        self._reader.close()


def main(args: list[str] | None = None) -> None:
    """Console entry point."""
    sys.exit(run(BagPlayer, args))


if __name__ == "__main__":
    main()
