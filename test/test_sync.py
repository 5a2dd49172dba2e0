"""FrameSynchronizer on scripted stamps and wall-clock arrivals."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.sync import MAX_EVENTS, FrameSynchronizer

MS = 1_000_000
CAMS = ["cam0", "cam1", "cam2", "cam3"]


def det(cam: str, stamp_ns: int) -> Detections:
    return Detections.empty(camera=cam, stamp_ns=stamp_ns)


def make(**kw) -> FrameSynchronizer:
    args = dict(slop_ns=5 * MS, deadline_ns=50 * MS, stale_timeout_ns=500 * MS, min_views=2)
    args.update(kw)
    return FrameSynchronizer(CAMS, **args)


def test_all_present_emits_on_last_view_with_median_stamp():
    sync = make()
    jitter = [0, 2, 1, 3]
    out = []
    for i, cam in enumerate(CAMS):
        out += sync.push(det(cam, 1000 * MS + jitter[i] * MS), now_ns=i)
        if i < 3:
            assert out == []
    assert len(out) == 1
    fs = out[0]
    assert fs.complete and list(fs.views) == CAMS
    # lower median of 1000, 1001, 1002, 1003 ms
    assert fs.stamp_ns == 1001 * MS
    assert fs.spread_ns == 3 * MS
    assert sync.counters["emitted_complete"] == 1


def test_stream_of_frames_in_stamp_order_with_shuffled_arrivals():
    sync = make()
    rng = np.random.default_rng(0)
    msgs = [(cam, f * 33 * MS + int(rng.integers(0, 3)) * MS) for f in range(20) for cam in CAMS]
    # arrivals interleaved within a frame and one frame of lag between cameras
    order = sorted(range(len(msgs)), key=lambda i: msgs[i][1] + (i % 4) * 20 * MS)
    out = []
    for n, i in enumerate(order):
        out += sync.push(det(*msgs[i]), now_ns=n * MS)
    stamps = [fs.stamp_ns for fs in out]
    assert len(out) == 20 and all(fs.complete for fs in out)
    assert stamps == sorted(stamps)
    assert sync.counters["dropped_late"] == 0


def test_missing_view_waits_for_deadline_then_emits_partial():
    sync = make()
    for cam in CAMS[:3]:
        assert sync.push(det(cam, 0), now_ns=0) == []
    assert sync.poll(now_ns=49 * MS) == []
    out = sync.poll(now_ns=50 * MS)
    assert len(out) == 1 and out[0].missing == ["cam3"] and sync.counters["emitted_partial"] == 1
    # the late view of that frame is dropped and counted, not emitted
    assert sync.push(det("cam3", 1 * MS), now_ns=60 * MS) == []
    assert sync.counters["dropped_late"] == 1
    assert any(k == "dropped_late" and "late cam3" in e for k, e in sync.pop_events())


def test_newer_message_decides_a_missing_view_without_waiting():
    sync = make()
    for cam in CAMS[:3]:
        sync.push(det(cam, 0), now_ns=0)
    # cam3 dropped frame 0 but sends frame 1: frame 0 is emitted at once
    out = sync.push(det("cam3", 33 * MS), now_ns=1 * MS)
    assert len(out) == 1 and out[0].missing == ["cam3"] and out[0].stamp_ns == 0


def test_dead_camera_goes_stale_then_others_flow_then_rejoins():
    sync = make()
    t = 0
    frame = 33 * MS
    # frame 0: all cameras
    for cam in CAMS:
        sync.push(det(cam, 0), now_ns=t)
    # cam3 dies: frames wait for the deadline until cam3 is stale
    emitted_at = []
    for f in range(1, 30):
        t = f * frame
        for cam in CAMS[:3]:
            for fs in sync.push(det(cam, f * frame), now_ns=t):
                emitted_at.append((fs.stamp_ns, t))
        for fs in sync.poll(now_ns=t + 10 * MS):
            emitted_at.append((fs.stamp_ns, t + 10 * MS))
    assert sync.counters["went_stale"] == 1
    assert "cam3" not in sync.live_cameras(t)
    # after stale (500 ms after cam3's last message) sets are emitted on arrival
    late = [(s, w) for s, w in emitted_at if w > 600 * MS]
    assert late and all(w - s <= 10 * MS for s, w in late) and all(w == s for s, w in late[-3:])
    # rejoin
    t = 30 * frame
    out = []
    for cam in reversed(CAMS):
        out += sync.push(det(cam, 30 * frame), now_ns=t)
    assert sync.counters["rejoined"] == 1
    assert len(out) == 1 and out[0].complete
    assert sync.staleness_s(t)["cam3"] == 0.0


def test_status_before_any_message():
    sync = make()
    assert sync.live_cameras(now_ns=0) == CAMS
    assert sync.staleness_s(now_ns=0)["cam0"] == float("inf")
    assert sync.live_cameras(now_ns=600 * MS) == []
    # Never heard from is said as such, not as a camera that stopped.
    texts = [text for kind, text in sync.pop_events() if kind == "went_stale"]
    assert len(texts) == len(CAMS)
    assert all("yet" in t and "since start-up" in t and "marked stale" not in t for t in texts)


def test_below_min_views_is_dropped_and_counted():
    sync = make(min_views=3)
    sync.push(det("cam0", 0), now_ns=0)
    sync.push(det("cam1", 0), now_ns=0)
    assert sync.poll(now_ns=100 * MS) == []
    assert sync.counters["dropped_incomplete"] == 2


def test_bounded_buffer_drops_oldest():
    sync = make(max_buffer=5)
    # cam1's clock is 10 s ahead: it never matches and would grow without bound
    for f in range(20):
        sync.push(det("cam1", 10_000 * MS + f * 33 * MS), now_ns=f)
    assert sync.buffered()["cam1"] == 5
    assert sync.counters["dropped_overflow"] == 15


def test_unknown_camera_counted_and_events_bounded():
    sync = make()
    assert sync.push(det("camX", 0), now_ns=0) == []
    assert sync.counters["dropped_unknown_camera"] == 1
    kind, text = sync.pop_events()[0]
    assert kind == "dropped_unknown_camera" and "camX" in text
    for _ in range(500):
        sync.push(det("camX", 0), now_ns=0)
    assert len(sync.pop_events()) == MAX_EVENTS and sync.pop_events() == []


def test_bag_loop_resets():
    sync = make()
    for f in range(5):
        for cam in CAMS:
            sync.push(det(cam, 5000 * MS + f * 33 * MS), now_ns=f * 33 * MS)
    # one message still buffered when the loop comes
    sync.push(det("cam0", 5000 * MS + 5 * 33 * MS), now_ns=200 * MS)
    out = []
    # the bag starts again from its first stamp, 5 s earlier
    for cam in CAMS:
        out += sync.push(det(cam, 0), now_ns=300 * MS)
    assert sync.counters["resets"] == 1 and sync.counters["dropped_reset"] == 1
    assert len(out) == 1 and out[0].stamp_ns == 0
    assert any(k == "resets" and "jumped back" in e for k, e in sync.pop_events())


def test_camera_with_an_offset_clock_is_late_not_a_restart():
    sync = make()
    for f in range(5):
        t = 5000 * MS + f * 33 * MS
        for cam in CAMS[:3]:
            sync.push(det(cam, t), now_ns=t)
        sync.push(det("cam3", t - 2000 * MS), now_ns=t)  # 2 s behind the others
    sync.poll(now_ns=6000 * MS)
    c = sync.counters
    assert c["resets"] == 0 and c["emitted"] == 5
    # every cam3 message is accounted for: too late, or alone in its window
    assert c["dropped_late"] + c["dropped_incomplete"] == 5 and c["dropped_late"] >= 3


def test_two_messages_in_one_window_keep_the_first():
    sync = make()
    sync.push(det("cam0", 0), now_ns=0)
    sync.push(det("cam0", 2 * MS), now_ns=0)
    out = []
    for cam in CAMS[1:]:
        out += sync.push(det(cam, 0), now_ns=0)
    assert len(out) == 1 and out[0].views["cam0"].stamp_ns == 0
    assert sync.counters["dropped_duplicate"] == 1


def test_bad_arguments():
    with pytest.raises(ValueError, match="min_views"):
        make(min_views=5)
    with pytest.raises(ValueError, match="unique"):
        FrameSynchronizer(["a", "a"], 1, 1, 1)


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.integers(0, 4),  # camera (4 = unknown)
            st.integers(0, 60),  # frame
            st.integers(-3, 3),  # stamp jitter (ms)
            st.integers(0, 80),  # arrival delay (ms)
        ),
        max_size=120,
    ),
    st.integers(1, 4),
)
def test_every_message_is_emitted_once_or_counted(msgs, min_views):
    sync = make(min_views=min_views, max_buffer=8)
    names = [*CAMS, "camX"]
    arrivals = sorted(
        (f * 33 * MS + delay * MS, names[c], f * 33 * MS + 1000 * MS + j * MS)
        for c, f, j, delay in msgs
    )
    out = []
    capture_spreads = []  # (capture-time spread, window) as the sets were made

    def keep(sets):
        phases = {c: round(p * 1e9) for c, p in sync.capture_phases_s().items()}
        for fs in sets:
            captures = [d.stamp_ns - phases[c] for c, d in fs.views.items()]
            capture_spreads.append((max(captures) - min(captures), sync.window_ns))
        out.extend(sets)

    for now, cam, stamp in arrivals:
        keep(sync.push(det(cam, stamp), now_ns=now))
        keep(sync.poll(now_ns=now + 5 * MS))
    stamps = [fs.stamp_ns for fs in out]
    assert all(a < b for a, b in itertools.pairwise(stamps))
    assert all(len(fs.views) >= min_views for fs in out)
    assert all(spread <= window for spread, window in capture_spreads)
    c = sync.counters
    drops = sum(v for k, v in c.items() if k.startswith("dropped_"))
    emitted_views = sum(len(fs.views) for fs in out)
    assert c["received"] == len(arrivals)
    assert c["received"] == emitted_views + drops + sum(sync.buffered().values())


def test_after_a_silence_the_first_camera_back_waits_for_the_others():
    sync = make()
    t = 5000 * MS
    sync.poll(now_ns=0)
    sync.poll(now_ns=t)  # every camera silent for 5 s: all stale
    assert sync.push(det("cam0", t), now_ns=t) == []
    out = []
    for cam in CAMS[1:]:
        out += sync.push(det(cam, t), now_ns=t + 2 * MS)
    assert len(out) == 1 and sorted(out[0].views) == CAMS
    assert sync.counters["dropped_incomplete"] == 0 and sync.counters["dropped_late"] == 0


def test_a_camera_running_ahead_does_not_make_the_others_late():
    sync = make()
    ahead = 400 * MS
    out = []
    # cam2's frames arrive first and alone; the other cameras' frames of the same
    # instants come after the deadline (a drained backlog on one side).
    for f in range(3):
        t = 1000 * MS + f * 33 * MS
        out += sync.push(det("cam2", t + ahead), now_ns=t)
    out += sync.poll(now_ns=1000 * MS + 300 * MS)
    for f in range(3):
        t = 1000 * MS + f * 33 * MS
        for cam in ("cam0", "cam1", "cam3"):
            out += sync.push(det(cam, t), now_ns=1400 * MS)
    out += sync.poll(now_ns=1600 * MS)
    assert sync.counters["dropped_late"] == 0
    assert [sorted(fs.views) for fs in out].count(["cam0", "cam1", "cam3"]) == 3


def test_a_camera_with_a_wrong_clock_is_left_out_and_reported():
    sync = make()
    out = []
    for f in range(40):
        t = 1000 * MS + f * 33 * MS
        for cam in CAMS[:3]:
            out += sync.push(det(cam, t), now_ns=t + 5 * MS)
        out += sync.push(det("cam3", t + 400 * MS), now_ns=t + 5 * MS)  # clock 0.4 s ahead
    events = [text for kind, text in sync.pop_events() if kind == "clock_offset_detected"]
    assert len(events) == 1 and "cam3" in events[0] and "ahead" in events[0]
    assert sync.counters["dropped_clock_offset"] >= 25
    # Once detected, frame sets come from the three cameras that agree, without waiting.
    late = [fs for fs in out if fs.stamp_ns > 1000 * MS + 15 * 33 * MS]
    assert late and all(sorted(fs.views) == CAMS[:3] for fs in late)
    # The clock is fixed: the camera is taken back.
    for f in range(40, 80):
        t = 1000 * MS + f * 33 * MS
        for cam in CAMS:
            out += sync.push(det(cam, t), now_ns=t + 5 * MS)
    assert sorted(out[-1].views) == CAMS
    assert any("agrees again" in text for _, text in sync.pop_events())


def test_two_cameras_cannot_outvote_each_other():
    sync = make()
    for f in range(30):
        t = 1000 * MS + f * 33 * MS
        sync.push(det("cam0", t), now_ns=t)
        sync.push(det("cam1", t + 400 * MS), now_ns=t)
    assert sync.counters["clock_offset_detected"] == 0


def run_rig(sync, stamps, delay_ms, frames=120, period=33 * MS, start=1000 * MS):
    """Push ``frames`` captures in arrival order and poll every 10 ms; returns the sets.

    ``stamps(f, cam)`` is a camera's stamp of capture ``f``; ``delay_ms[cam]`` how
    long after its stamp its message arrives.
    """
    arrivals = sorted(
        (stamps(f, cam) + delay_ms.get(cam, 0) * MS, i, cam, stamps(f, cam))
        for f in range(frames)
        for i, cam in enumerate(CAMS)
    )
    out = []
    poll_at = start
    for now, _, cam, stamp in arrivals:
        while poll_at < now:
            out += sync.poll(now_ns=poll_at)
            poll_at += 10 * MS
        out += sync.push(det(cam, stamp), now_ns=now)
    out += sync.poll(now_ns=arrivals[-1][0] + 2000 * MS)
    return out


def test_a_correctly_stamped_camera_arriving_late_is_fused():
    # cam3's pose node is slow: each of its frames arrives 300 ms after its stamp,
    # the others' 5 ms after. Its stamps are right: nothing to flag, all to fuse.
    sync = make(deadline_ns=100 * MS)
    start = 1000 * MS
    out = run_rig(sync, lambda f, cam: start + f * 33 * MS, {"cam3": 300, "cam0": 5, "cam1": 5,
                                                             "cam2": 5})  # fmt: skip
    c = sync.counters
    assert c["clock_offset_detected"] == 0 and c["dropped_clock_offset"] == 0
    assert not [e for k, e in sync.pop_events() if k == "clock_offset_detected"]
    lag = sync.arrival_lag_s()
    assert lag["cam3"] == pytest.approx(0.295, abs=0.002)
    assert all(abs(lag[cam]) < 0.001 for cam in CAMS[:3])
    # Once its lag is learned (10 messages, then the windows already emitted pass),
    # every capture is one complete frame set.
    settled = [fs for fs in out if fs.stamp_ns >= start + 1000 * MS]
    assert len(settled) == 120 - 31 and all(fs.complete for fs in settled)
    assert len(out) == 120 and c["emitted_complete"] >= 100


def test_a_camera_later_than_max_wait_is_not_waited_for():
    sync = make(deadline_ns=50 * MS, max_wait_ns=500 * MS, max_buffer=60)
    start = 1000 * MS
    out = run_rig(sync, lambda f, cam: start + f * 33 * MS, {"cam3": 700})
    assert sync.counters["clock_offset_detected"] == 0
    assert sync.arrival_lag_s()["cam3"] == pytest.approx(0.7, abs=0.002)
    # The three others flow at the deadline; cam3's frames come too late for any set.
    assert len(out) == 120 and all(fs.missing == ["cam3"] for fs in out)
    assert sync.counters["dropped_late"] == 120


def test_two_late_cameras_do_not_make_the_two_punctual_ones_look_ahead():
    sync = make()
    start = 1000 * MS
    out = run_rig(sync, lambda f, cam: start + f * 33 * MS, {"cam2": 300, "cam3": 300})
    assert sync.counters["clock_offset_detected"] == 0
    assert sum(fs.complete for fs in out) >= 100


def test_free_running_shutters_make_one_set_per_capture():
    # No common trigger: shutters at -6, 0, +4 and +9 ms, stamps jittering 1.5 ms.
    shutter = dict(zip(CAMS, (-6 * MS, 0, 4 * MS, 9 * MS), strict=True))
    rng = np.random.default_rng(3)
    jitter = np.round(rng.normal(0, 1.5 * MS, (300, 4))).astype(np.int64)
    period = 33_333_333
    start = 1000 * MS

    def stamp(f, cam):
        return start + f * period + shutter[cam] + int(jitter[f, CAMS.index(cam)])

    def sets(**kw):
        sync = make(slop_ns=10 * MS, deadline_ns=100 * MS, **kw)
        return sync, run_rig(sync, stamp, {cam: 2 for cam in CAMS}, frames=300)

    sync, out = sets()
    assert len(out) == 300 and sum(fs.complete for fs in out) >= 295
    assert sync.window_ns == pytest.approx(period / 2, abs=1 * MS)
    # Phases centred on the rig: the shutter offsets less their circular mean (1.75 ms).
    phases = sync.capture_phases_s()
    for cam, offset in shutter.items():
        assert phases[cam] == pytest.approx((offset - 1.75 * MS) * 1e-9, abs=0.001)
    # Each view keeps its own camera's stamp.
    f = round((out[150].stamp_ns - start) / period)
    assert {cam: d.stamp_ns for cam, d in out[150].views.items()} == {
        cam: stamp(f, cam) for cam in CAMS
    }
    # The phases do most of the work: a fixed 10 ms window on capture times holds too.
    fixed, out = sets(slop_period_fraction=0.0)
    assert len(out) == 300 and fixed.window_ns == 10 * MS


def test_a_backlog_read_after_a_fresh_camera_is_not_stale():
    """A node reading its queues in turn reads a camera that just came back at once,
    and the others' backlog behind it: pushes then come out of arrival order. The
    backlogged cameras are alive (they are being read), and the fresh camera's
    frames wait for theirs instead of making windows of their own."""
    sync = make(max_buffer=60)  # the fusion node's default: 2 s at 30 fps
    frame = 33 * MS
    behind = 36 * frame  # backlog longer than stale_timeout (500 ms)
    out = []
    for f in range(60):
        read_at = 2000 * MS + f * frame
        clock = read_at - behind  # the arrival the backlogged queues were read up to
        out += sync.push(det("cam1", read_at), now_ns=clock, arrival_ns=read_at)
        for cam in ("cam0", "cam2", "cam3"):
            out += sync.push(det(cam, clock), now_ns=clock)
        out += sync.poll(now_ns=clock + 10 * MS)
    assert sync.counters["went_stale"] == 0
    assert sync.counters["dropped_incomplete"] == 0
    with_cam1 = [fs for fs in out if "cam1" in fs.views]
    assert with_cam1 and all(fs.complete for fs in with_cam1)


def test_pushes_out_of_arrival_order_keep_every_camera_live():
    """Judged on each message's own arrival, the backlogged cameras would look silent
    for the backlog's length every time the fresh camera is read."""
    sync = make()
    behind = 1200 * MS
    for f in range(60):
        read_at = 2000 * MS + f * 33 * MS
        sync.push(det("cam1", read_at), now_ns=read_at)
        for cam in ("cam0", "cam2", "cam3"):
            sync.push(det(cam, read_at - behind), now_ns=read_at - behind)
    assert sync.counters["went_stale"] == 0
