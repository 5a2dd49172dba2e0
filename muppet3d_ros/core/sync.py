"""Approximate-time synchronisation of per-camera detection streams into frame sets.

The synchroniser groups one :class:`Detections` per camera whose header stamps lie
within ``slop`` of each other. It is greedy and online, like message_filters'
approximate-time policy, but it never stalls on a missing input:

* the window is anchored at the oldest buffered stamp (the *pivot*) and spans
  ``[pivot, pivot + slop]``;
* a set is emitted as soon as every live camera is *decided* for that window: it
  has a message inside it, or it already has a newer one (so, stamps being
  monotonic per camera, it will never fill the window);
* otherwise the set is emitted ``deadline`` after the pivot arrived (wall clock),
  with the views present, if there are at least ``min_views`` of them;
* a camera that has sent nothing for ``stale_timeout`` is *stale* and no longer
  holds the others back; it rejoins with its next message.

Time comes in as ``now_ns`` arguments (the node passes its wall clock), so the
behaviour is deterministic under test. Every message that is not emitted is
counted under a reason in :attr:`FrameSynchronizer.counters`, and the reason is
also queued as a human-readable event (:meth:`FrameSynchronizer.pop_events`).
"""

from __future__ import annotations

import bisect
import collections
import statistics
from collections.abc import Sequence
from dataclasses import dataclass, field

from .detections import Detections


@dataclass
class FrameSet:
    """One synchronised set of camera views.

    Attributes:
        stamp_ns: reference stamp of the set: the lower median of the view stamps,
            so it is always the stamp of one of the source images and one camera
            with an offset clock cannot drag it (as the earliest stamp would).
        views: camera name -> detections of that camera, in rig order.
        missing: cameras of the synchroniser that have no view in this set.
    """

    stamp_ns: int
    views: dict[str, Detections]
    missing: list[str] = field(default_factory=list)

    @property
    def complete(self) -> bool:
        """Whether every camera contributed a view."""
        return not self.missing

    @property
    def spread_ns(self) -> int:
        """Largest stamp difference between two views of the set."""
        stamps = [d.stamp_ns for d in self.views.values()]
        return max(stamps) - min(stamps) if stamps else 0


@dataclass
class _Pending:
    """A buffered message and its wall-clock arrival time."""

    stamp_ns: int
    arrival_ns: int
    det: Detections


MAX_EVENTS = 100

COUNTER_NAMES = (
    "received",
    "emitted",
    "emitted_complete",
    "emitted_partial",
    "dropped_late",
    "dropped_duplicate",
    "dropped_overflow",
    "dropped_incomplete",
    "dropped_reset",
    "dropped_unknown_camera",
    "resets",
    "went_stale",
    "rejoined",
    "dropped_clock_offset",
    "clock_offset_detected",
)

# Messages per camera whose (arrival - stamp) median decides a clock offset.
OFFSET_WINDOW = 30
OFFSET_MIN_SAMPLES = 10


class FrameSynchronizer:
    """Approximate-time synchroniser over N camera streams (see the module docstring).

    Args:
        cameras: camera names; frame-set views follow this order.
        slop_ns: largest stamp difference between the views of one set.
        deadline_ns: how long (wall clock) a window may wait for missing cameras
            after its oldest message arrived.
        stale_timeout_ns: a camera silent this long (wall clock) stops holding the
            others back until it publishes again.
        min_views: fewest views a set needs; smaller sets are dropped (counted).
        max_buffer: messages buffered per camera; the oldest is dropped beyond it.
        reset_jump_ns: a stamp this far behind the newest stamp of the same camera
            means the source restarted (a bag loop): buffers and history are cleared.
        max_clock_offset_ns: with three cameras or more, a camera whose stamps
            sit this far from the others' (median of arrival - stamp, against the
            median over cameras, up to ``reset_jump_ns``) has a wrong clock: its
            messages are left out, counted and reported, until it agrees again
            within half of it. Its frames would otherwise meet the others' frames
            of another instant.
    """

    def __init__(
        self,
        cameras: Sequence[str],
        slop_ns: int,
        deadline_ns: int,
        stale_timeout_ns: int,
        min_views: int = 2,
        max_buffer: int = 30,
        reset_jump_ns: int = 1_000_000_000,
        max_clock_offset_ns: int = 200_000_000,
    ) -> None:
        if not cameras:
            raise ValueError("FrameSynchronizer needs at least one camera name")
        if len(set(cameras)) != len(cameras):
            raise ValueError(f"camera names must be unique, got {list(cameras)}")
        if slop_ns < 0 or deadline_ns < 0 or stale_timeout_ns <= 0 or max_buffer < 1:
            raise ValueError(
                "FrameSynchronizer needs slop_ns >= 0, deadline_ns >= 0, "
                f"stale_timeout_ns > 0 and max_buffer >= 1 (got {slop_ns}, {deadline_ns}, "
                f"{stale_timeout_ns}, {max_buffer})"
            )
        if not 1 <= min_views <= len(cameras):
            raise ValueError(f"min_views must be in 1..{len(cameras)}, got {min_views}")
        self.cameras = list(cameras)
        self.slop_ns = int(slop_ns)
        self.deadline_ns = int(deadline_ns)
        self.stale_timeout_ns = int(stale_timeout_ns)
        self.min_views = int(min_views)
        self.max_buffer = int(max_buffer)
        self.reset_jump_ns = int(reset_jump_ns)
        self.max_clock_offset_ns = int(max_clock_offset_ns)
        self.counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        # Bounded, so an owner that never reads them cannot make memory grow.
        self._events: collections.deque[tuple[str, str]] = collections.deque(maxlen=MAX_EVENTS)
        self._start_ns: int | None = None
        self._clear()

    def _clear(self) -> None:
        self._buffers: dict[str, list[_Pending]] = {c: [] for c in self.cameras}
        self._last_arrival: dict[str, int | None] = dict.fromkeys(self.cameras)
        self._stale: dict[str, bool] = dict.fromkeys(self.cameras, False)
        # Stamps at or before the horizon belong to windows already emitted.
        self._horizon_ns: int | None = None
        # Newest stamp per camera: a camera jumping back past its own history is a
        # restart, while a camera whose clock is merely offset is not.
        self._newest_ns: dict[str, int | None] = dict.fromkeys(self.cameras)
        self._grace_until_ns = -1
        self._lag: dict[str, collections.deque[int]] = {
            c: collections.deque(maxlen=OFFSET_WINDOW) for c in self.cameras
        }
        self._offset: dict[str, bool] = dict.fromkeys(self.cameras, False)

    # ------------------------------------------------------------------ input

    def push(self, det: Detections, now_ns: int) -> list[FrameSet]:
        """Buffer one camera message; return the frame sets it completes, in stamp order."""
        self._start(now_ns)
        self.counters["received"] += 1
        cam, stamp = det.camera, int(det.stamp_ns)
        if cam not in self._buffers:
            self._count(
                "dropped_unknown_camera",
                f"dropped detections from unknown camera {cam!r} (stamp {stamp}); "
                f"the synchroniser expects {self.cameras}: check the 'cameras' parameter "
                "and the camera_name of the publisher",
            )
            return []
        newest = self._newest_ns[cam]
        if newest is not None and stamp < newest - self.reset_jump_ns:
            self._reset(cam, stamp)
        arrivals = [t for t in self._last_arrival.values() if t is not None]
        if not arrivals or now_ns - max(arrivals) > self.stale_timeout_ns:
            # Every camera was silent (start-up, a paused source): none of them is
            # stale, so the first one back waits for the others up to the deadline.
            self._grace_until_ns = now_ns + self.deadline_ns
            self._stale = dict.fromkeys(self.cameras, False)
        # A late message still shows the camera is alive.
        self._last_arrival[cam] = now_ns
        if self._stale[cam]:
            self._stale[cam] = False
            self._count("rejoined", f"camera {cam} publishes again and rejoins the sync")
        if self._clock_offset(cam, stamp, now_ns):
            self.counters["dropped_clock_offset"] += 1
            return self._drain(now_ns)
        if self._horizon_ns is not None and stamp <= self._horizon_ns:
            self._count(
                "dropped_late",
                f"dropped late {cam} message (stamp {stamp} ns is not after the last "
                f"emitted window ending {self._horizon_ns} ns); raise 'sync_deadline' "
                "if this camera is often slower than the others",
            )
            return []
        newest = self._newest_ns[cam]
        self._newest_ns[cam] = stamp if newest is None else max(newest, stamp)
        buf = self._buffers[cam]
        keys = [p.stamp_ns for p in buf]
        pos = bisect.bisect_right(keys, stamp)
        if buf and pos > 0 and buf[pos - 1].stamp_ns == stamp:
            self._count("dropped_duplicate", f"dropped second {cam} message with stamp {stamp}")
            return []
        buf.insert(pos, _Pending(stamp, now_ns, det))
        if len(buf) > self.max_buffer:
            old = buf.pop(0)
            self._count(
                "dropped_overflow",
                f"{cam} buffer full ({self.max_buffer}): dropped its oldest message "
                f"(stamp {old.stamp_ns}); its stamps may not match the other cameras' clocks",
            )
        return self._drain(now_ns)

    def poll(self, now_ns: int) -> list[FrameSet]:
        """Emit the frame sets whose deadline has passed (call from a timer)."""
        self._start(now_ns)
        return self._drain(now_ns)

    # ----------------------------------------------------------------- status

    def pop_events(self) -> list[tuple[str, str]]:
        """``(counter name, human-readable reason)`` of every drop, reset and stale/rejoin
        since the last call (the latest :data:`MAX_EVENTS` of them)."""
        events = list(self._events)
        self._events.clear()
        return events

    def live_cameras(self, now_ns: int) -> list[str]:
        """Cameras that are not stale at ``now_ns``."""
        self._start(now_ns)
        self._update_stale(now_ns)
        return [c for c in self.cameras if not self._stale[c]]

    def staleness_s(self, now_ns: int) -> dict[str, float]:
        """Seconds since each camera's last message, late ones included (inf if none yet)."""
        return {
            c: float("inf") if t is None else (now_ns - t) * 1e-9
            for c, t in self._last_arrival.items()
        }

    def buffered(self) -> dict[str, int]:
        """Messages waiting per camera."""
        return {c: len(b) for c, b in self._buffers.items()}

    # -------------------------------------------------------------- internals

    def _start(self, now_ns: int) -> None:
        if self._start_ns is None:
            self._start_ns = now_ns

    def _count(self, name: str, event: str, n: int = 1) -> None:
        self.counters[name] += n
        self._events.append((name, event))

    def _reset(self, cam: str, stamp: int) -> None:
        pending = sum(len(b) for b in self._buffers.values())
        self._events.append(
            (
                "resets",
                f"stamp of {cam} jumped back from {self._newest_ns[cam]} to {stamp} ns "
                f"(more than {self.reset_jump_ns * 1e-9:g} s): source restarted, "
                f"synchroniser reset, {pending} buffered messages dropped",
            )
        )
        self.counters["resets"] += 1
        self.counters["dropped_reset"] += pending
        self._clear()

    def _clock_offset(self, cam: str, stamp: int, now_ns: int) -> bool:
        """Whether ``cam``'s clock is off from the others' (see ``max_clock_offset_ns``)."""
        newest = self._newest_ns[cam]
        if newest is not None and stamp > newest + self.reset_jump_ns:
            self._lag[cam].clear()  # a new source (the next bag): its history starts here
        self._lag[cam].append(now_ns - stamp)
        enough = {c: lag for c, lag in self._lag.items() if len(lag) >= OFFSET_MIN_SAMPLES}
        if len(enough) < 3 or cam not in enough:
            return self._offset[cam]
        medians = {c: statistics.median(lag) for c, lag in enough.items()}
        offset = medians[cam] - statistics.median(medians.values())
        # Beyond reset_jump the "offset" is cameras still switching from one source
        # to the next; such stamps never meet in a window anyway.
        if not self._offset[cam] and self.max_clock_offset_ns < abs(offset) <= self.reset_jump_ns:
            self._offset[cam] = True
            self._buffers[cam].clear()
            ahead = "ahead of" if offset < 0 else "behind"
            self._count(
                "clock_offset_detected",
                f"camera {cam}'s stamps are {abs(offset) * 1e-6:.0f} ms {ahead} the other "
                "cameras' (median arrival - stamp): its frames are left out of frame sets "
                "until it agrees again; fix the camera's clock (PTP/NTP) or its driver's stamps",
            )
        elif self._offset[cam] and abs(offset) <= self.max_clock_offset_ns / 2:
            self._offset[cam] = False
            self._events.append(("clock_offset_detected", f"camera {cam}'s clock agrees again"))
        return self._offset[cam]

    def _update_stale(self, now_ns: int) -> None:
        assert self._start_ns is not None
        if now_ns < self._grace_until_ns:
            return
        for c in self.cameras:
            last = self._last_arrival[c]
            since = self._start_ns if last is None else last
            if not self._stale[c] and now_ns - since > self.stale_timeout_ns:
                self._stale[c] = True
                self._count(
                    "went_stale",
                    f"camera {c} sent nothing for {(now_ns - since) * 1e-9:.2f} s: marked stale, "
                    "the other cameras no longer wait for it",
                )

    def _drain(self, now_ns: int) -> list[FrameSet]:
        self._update_stale(now_ns)
        out: list[FrameSet] = []
        while True:
            heads = {c: b[0] for c, b in self._buffers.items() if b}
            if not heads:
                return out
            pivot = min(heads.values(), key=lambda p: (p.stamp_ns, p.arrival_ns))
            end = pivot.stamp_ns + self.slop_ns
            present = {c: p for c, p in heads.items() if p.stamp_ns <= end}
            undecided = [
                c
                for c in self.cameras
                if not (self._stale[c] or self._offset[c]) and c not in present and c not in heads
            ]
            if undecided and now_ns - pivot.arrival_ns < self.deadline_ns:
                return out
            for c in present:
                self._buffers[c].pop(0)
            if len(present) < self.min_views:
                # Only emitted sets move the horizon: a camera running ahead of the
                # others (a backlog draining, an offset clock) must not turn their
                # older messages into late ones.
                self._count(
                    "dropped_incomplete",
                    f"dropped window at {pivot.stamp_ns} ns with only {sorted(present)} "
                    f"(fewer than min_views={self.min_views})",
                    len(present),
                )
                continue
            self._horizon_ns = end
            self._purge_horizon()
            views = {c: present[c].det for c in self.cameras if c in present}
            stamps = sorted(p.stamp_ns for p in present.values())
            missing = [c for c in self.cameras if c not in present]
            out.append(FrameSet(stamps[(len(stamps) - 1) // 2], views, missing))
            self.counters["emitted"] += 1
            self.counters["emitted_partial" if missing else "emitted_complete"] += 1

    def _purge_horizon(self) -> None:
        """Drop buffered messages a just-emitted window has overtaken (a second one per window)."""
        assert self._horizon_ns is not None
        for c, buf in self._buffers.items():
            n = 0
            while n < len(buf) and buf[n].stamp_ns <= self._horizon_ns:
                n += 1
            if n:
                del buf[:n]
                self._count(
                    "dropped_duplicate",
                    f"dropped {n} {c} message(s) inside an already emitted window "
                    f"(ending {self._horizon_ns} ns): camera faster than slop allows",
                    n,
                )
