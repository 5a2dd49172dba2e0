"""FrameSetQueue: frames grouped by capture, whole captures shed when the consumer lags."""

from __future__ import annotations

import pytest

from muppet3d_ros.core.frame_queue import FrameSetQueue

MS = 1_000_000
CAMS = ["cam0", "cam1", "cam2", "cam3"]


def queue(**kw) -> FrameSetQueue:
    return FrameSetQueue(CAMS, **{"slop_ns": 15 * MS, "wait_ns": 20 * MS, **kw})


def add_set(q: FrameSetQueue, stamp: int, now: int, cams=CAMS, offsets=None) -> list:
    shed = []
    for i, cam in enumerate(cams):
        shed += q.add(cam, stamp + (offsets[i] if offsets else 0), (cam, stamp), now)
    return shed


def test_a_complete_capture_is_ready_at_once():
    q = queue()
    add_set(q, 1000 * MS, now=0, cams=CAMS[:3])
    assert q.take(1 * MS) is None  # cam3 still to come
    add_set(q, 1000 * MS, now=2 * MS, cams=CAMS[3:])
    s = q.take(2 * MS)
    assert s is not None and sorted(s.items) == CAMS and len(q) == 0


def test_free_running_shutters_make_one_set_per_capture():
    q = queue()
    offsets = [-6 * MS, 0, 4 * MS, 9 * MS]
    for f in range(5):
        add_set(q, 1000 * MS + f * 33 * MS, now=f * 33 * MS, offsets=offsets)
        s = q.take(f * 33 * MS)
        assert s is not None and sorted(s.items) == CAMS


def test_shutters_further_apart_than_the_slop_are_grouped_once_their_phases_are_learned():
    q = queue()
    offsets = [0, 8 * MS, 16 * MS, 24 * MS]  # 24 ms apart, slop 15 ms, 30 fps
    sets = []
    for f in range(12):
        t = f * 33 * MS
        add_set(q, 1000 * MS + t, now=t, offsets=offsets)
        while (s := q.take(t + 30 * MS)) is not None:
            sets.append(s)
    # The first captures split while the period and phases are unknown; then one
    # complete set per capture, and no frame is taken for late.
    assert all(sorted(s.items) == CAMS for s in sets[-8:]), [sorted(s.items) for s in sets]
    stamps = [1000 * MS + f * 33 * MS for f in range(4, 12)]
    assert [s.items["cam0"][1] for s in sets[-8:]] == stamps
    assert q.late == 0


def test_an_incomplete_set_waits_then_goes_alone():
    q = queue()
    add_set(q, 1000 * MS, now=0, cams=CAMS[:2])
    assert q.take(19 * MS) is None
    s = q.take(20 * MS)
    assert s is not None and sorted(s.items) == CAMS[:2]
    assert q.next_deadline_ns() is None


def test_an_incomplete_set_overtaken_by_a_complete_one_goes_at_once():
    q = queue()
    add_set(q, 1000 * MS, now=0, cams=CAMS[:3])  # cam3 lost this frame
    add_set(q, 1033 * MS, now=5 * MS)
    first = q.take(5 * MS)
    assert first is not None and first.stamp_ns == 1000 * MS and len(first.items) == 3
    assert q.take(5 * MS).stamp_ns == 1033 * MS


def test_a_busy_consumer_sheds_whole_oldest_captures():
    q = queue(max_waiting=1)
    shed = []
    for f in range(5):  # the consumer takes nothing while five captures arrive
        shed += add_set(q, 1000 * MS + f * 33 * MS, now=f * 33 * MS)
    assert [s.stamp_ns for s in shed] == [1000 * MS + f * 33 * MS for f in range(3)]
    assert all(sorted(s.items) == CAMS for s in shed)
    # What is left are whole captures, oldest first.
    assert [q.take(200 * MS).stamp_ns for _ in range(2)] == [1099 * MS, 1132 * MS]


def test_a_frame_of_a_capture_already_taken_is_late():
    q = queue()
    add_set(q, 1000 * MS, now=0, cams=CAMS[:3])
    q.take(30 * MS)
    assert q.add("cam3", 1000 * MS, "x", 31 * MS) == [] and q.late == 1 and len(q) == 0


def test_bad_arguments():
    with pytest.raises(ValueError, match="max_waiting"):
        FrameSetQueue(CAMS, 1, 1, max_waiting=0)
