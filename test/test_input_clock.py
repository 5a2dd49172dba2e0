"""InputClock: the synchroniser's clock while a node drains its input queues."""

from __future__ import annotations

from muppet3d_ros.core.input_clock import InputClock

MS = 1_000_000
POLL = 10 * MS


def test_idle_queues_leave_the_clock_at_now():
    clock = InputClock(POLL)
    assert clock.now_ns(5_000 * MS, 0) == 5_000 * MS
    clock.read("cam0", arrival_ns=4_999 * MS, waited_ns=1 * MS, mono_ns=100 * MS)
    assert not clock.behind(101 * MS)
    assert clock.now_ns(5_000 * MS, 101 * MS) == 5_000 * MS


def test_the_clock_stands_at_the_slowest_queue_being_drained():
    clock = InputClock(POLL)
    # cam1 came back: read as it arrives; cam0's backlog is read 1.2 s behind.
    clock.read("cam1", arrival_ns=3_000 * MS, waited_ns=0, mono_ns=3_000 * MS)
    clock.read("cam0", arrival_ns=1_800 * MS, waited_ns=1_200 * MS, mono_ns=3_000 * MS)
    assert clock.draining(3_001 * MS) == ["cam0"]
    assert clock.now_ns(3_001 * MS, 3_001 * MS) == 1_800 * MS
    # A queue that emptied (cam0 went silent) stops holding the clock back after
    # as long again as its last message had waited.
    assert clock.now_ns(4_300 * MS, 4_300 * MS) == 4_300 * MS


def test_a_late_timer_holds_the_clock_at_the_last_arrival():
    clock = InputClock(POLL)
    clock.tick(0)
    clock.read("cam0", arrival_ns=1_000 * MS, waited_ns=0, mono_ns=1 * MS)
    clock.tick(10 * MS)
    assert not clock.stalled
    clock.tick(400 * MS)  # the node could not run for 390 ms
    assert clock.stalled and clock.behind(400 * MS)
    assert clock.now_ns(1_400 * MS, 400 * MS) == 1_000 * MS
    clock.tick(410 * MS)
    assert clock.now_ns(1_410 * MS, 410 * MS) == 1_410 * MS
