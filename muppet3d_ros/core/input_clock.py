"""The clock a node that reads several input queues in turn judges deadlines on.

A message arrives when the middleware received it, however long it then waited
in the node's queue: the node's own backlog is not a camera arriving late. Two
things make the wall clock wrong for deadlines and staleness then:

* rclpy's executor runs due timers before queued messages, so a timer that comes
  late (the node could not run) finds input already delivered but unread;
* it takes one message from each ready queue in turn, so a camera whose queue is
  short (it just came back, or it is faster) is read up to now while the others
  are read seconds behind. Judged on the fresh camera's arrivals, the windows
  that wait for the others' views would time out with those views still queued.

So the clock stands at the earliest arrival that any queue still being drained
was read up to. A queue counts as being drained while the message read from it
last had waited longer than a poll period, for as long again after it was read:
a queue that held input that long may still, and one that has emptied (a
camera gone silent) stops holding the clock back within that time.
"""

from __future__ import annotations


class InputClock:
    """Per-queue read bookkeeping and the clock it gives (see the module docstring).

    Args:
        poll_period_ns: the node's timer period; a read that waited longer, or a
            timer more than two periods late, means input may be queued.
    """

    def __init__(self, poll_period_ns: int) -> None:
        self.poll_period_ns = int(poll_period_ns)
        # Per queue: (arrival, time waited, monotonic time read) of its last message.
        self._reads: dict[str, tuple[int, int, int]] = {}
        self._last_arrival_ns: int | None = None
        self._last_tick_ns: int | None = None
        self.stalled = False

    def read(self, queue: str, arrival_ns: int, waited_ns: int, mono_ns: int) -> None:
        """Note that a message of ``queue``, which arrived at ``arrival_ns`` (node clock)
        and waited ``waited_ns``, was read at ``mono_ns`` (monotonic)."""
        self._reads[queue] = (int(arrival_ns), int(waited_ns), int(mono_ns))
        self._last_arrival_ns = int(arrival_ns)

    def tick(self, mono_ns: int) -> None:
        """Note a run of the node's poll timer; one more than two periods late is a stall."""
        last = self._last_tick_ns
        self.stalled = last is not None and mono_ns - last > 2 * self.poll_period_ns
        self._last_tick_ns = int(mono_ns)

    def draining(self, mono_ns: int) -> list[str]:
        """Queues that may still hold input, by their last read."""
        return [
            q
            for q, (_, waited, read) in self._reads.items()
            if waited > self.poll_period_ns and mono_ns - read < waited
        ]

    def behind(self, mono_ns: int) -> bool:
        """Whether input may be waiting unread."""
        return self._last_arrival_ns is not None and (self.stalled or bool(self.draining(mono_ns)))

    def now_ns(self, now_ns: int, mono_ns: int) -> int:
        """The clock: ``now_ns`` (node clock), held back while input may be unread."""
        if self._last_arrival_ns is None:
            return now_ns
        held = [self._reads[q][0] for q in self.draining(mono_ns)]
        if self.stalled:
            held.append(self._last_arrival_ns)
        return min([now_ns, *held])
