"""Back pressure for replay: at most N frame sets ahead of the graph's output (no ROS needed).

A bag replayed in real time into a graph slower than the recording loses
frames, and how many depends on the machine. For offline evaluation the
player instead sends a frame set (the camera messages of one capture) only
while fewer than ``max_in_flight`` sets wait for the graph's output, so every
machine fuses every set, only the wall time differs.
"""

from __future__ import annotations

import collections

# Message types that begin with a std_msgs/Header: their stamp groups frame sets.
STAMPED_FRAME_TYPES = frozenset(
    {
        "sensor_msgs/msg/Image",
        "sensor_msgs/msg/CompressedImage",
        "muppet3d_ros/msg/Detection2DArray",
    }
)
# Messages of one capture carry stamps at most this far apart (free-running shutters).
SET_SLOP_NS = 15_000_000


def header_stamp_ns(cdr: bytes) -> int:
    """The header stamp of a serialised message that begins with a std_msgs/Header.

    CDR: a 4-byte encapsulation header (byte 1 odd = little endian), then
    ``stamp.sec`` (int32) and ``stamp.nanosec`` (uint32).
    """
    if len(cdr) < 12:
        raise ValueError(f"a {len(cdr)}-byte message cannot start with a std_msgs/Header")
    order = "little" if cdr[1] & 1 else "big"
    sec = int.from_bytes(cdr[4:8], order, signed=True)
    nanosec = int.from_bytes(cdr[8:12], order)
    return sec * 1_000_000_000 + nanosec


class Pacer:
    """Counts the frame sets sent but not yet acknowledged by the graph's output.

    An output stamped S acknowledges every set whose first stamp is at most S
    (plus the set slop): sets are fused in stamp order, and one the graph
    dropped is covered by the next one it publishes. A set that nothing
    acknowledges within ``timeout_ns`` of the last progress is given up
    (counted in :attr:`timeouts`), so a graph that drops the last sets, or
    stopped, delays the replay by at most that much.
    """

    def __init__(self, max_in_flight: int, timeout_ns: int, slop_ns: int = SET_SLOP_NS) -> None:
        if max_in_flight < 1 or timeout_ns <= 0:
            raise ValueError(
                f"max_in_flight must be >= 1 and pace_timeout > 0 (got {max_in_flight}, "
                f"{timeout_ns * 1e-9:g} s)"
            )
        self.max_in_flight = max_in_flight
        self.timeout_ns = timeout_ns
        self.slop_ns = slop_ns
        self.sets = 0
        self.timeouts = 0
        self.waited_s = 0.0
        self._in_flight: collections.deque[int] = collections.deque()
        self._current: int | None = None
        self._ack = -(2**63)
        self._progress_ns = 0

    @property
    def in_flight(self) -> int:
        self._prune()
        return len(self._in_flight)

    def starts_set(self, stamp_ns: int) -> bool:
        """Whether a message of this stamp opens a new frame set."""
        return self._current is None or abs(stamp_ns - self._current) > self.slop_ns

    def sent(self, stamp_ns: int, now_ns: int) -> None:
        """A frame message of ``stamp_ns`` goes out now."""
        if self.starts_set(stamp_ns):
            self._current = stamp_ns
            self._in_flight.append(stamp_ns)
            self.sets += 1
            self._progress_ns = now_ns

    def acknowledged(self, stamp_ns: int, now_ns: int) -> None:
        """The graph published an output of this stamp."""
        if stamp_ns > self._ack:
            self._ack = stamp_ns
            self._progress_ns = now_ns

    def blocked(self, now_ns: int) -> bool:
        """Whether the next frame set must wait (``max_in_flight`` unacknowledged)."""
        if self.in_flight < self.max_in_flight:
            return False
        if now_ns - self._progress_ns < self.timeout_ns:
            return True
        self._give_up(1, now_ns)
        return False

    def resumed(self, waited_s: float) -> float:
        """The player sends again after waiting ``waited_s`` for the graph; returns it."""
        self.waited_s += waited_s
        return waited_s

    def draining(self, now_ns: int) -> bool:
        """At the end of the bag: whether sets are still in flight (and not timed out)."""
        if not self.in_flight:
            return False
        if now_ns - self._progress_ns < self.timeout_ns:
            return True
        self._give_up(len(self._in_flight), now_ns)
        return False

    def _give_up(self, n: int, now_ns: int) -> None:
        for _ in range(n):
            self._in_flight.popleft()
        self.timeouts += n
        self._progress_ns = now_ns

    def _prune(self) -> None:
        while self._in_flight and self._in_flight[0] <= self._ack + self.slop_ns:
            self._in_flight.popleft()
