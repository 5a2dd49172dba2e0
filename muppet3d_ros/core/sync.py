"""Synchronisation of per-camera detection streams into frame sets, one per capture.

The synchroniser groups one :class:`Detections` per camera and capture. It is
greedy and online, like message_filters' approximate-time policy, but it never
stalls on a missing input, and it learns the rig's timing from the stream itself
(:class:`RigTiming`):

* **Capture slots.** Each camera's frame period (median stamp step) and its
  *capture phase* are learned: the offset of its stamps from the rig's capture
  instants, measured against the other cameras' stamps of the same capture.
  Cameras without a common trigger free-run with shutters a few ms apart; a
  message's *capture time* (its stamp minus its camera's phase) takes that out,
  and sets are grouped on capture times. The window is anchored at the oldest
  buffered capture time (the *pivot*) and spans ``[pivot, pivot + window]``: the
  window is ``slop`` until the frame period is known, then grows to
  ``slop_period_fraction`` of it, so one set is made per capture period however
  far apart the shutters and however much the stamps jitter.
* **Decided views.** A set is emitted as soon as every live camera is decided for
  its window: it has a message inside it, or it already has a newer one (stamps
  being monotonic per camera, it will never fill the window). Until the frame
  period is known, only a message past twice the window decides its camera: one
  just past it may be the same capture of a shutter further off than the slop.
* **Late cameras.** Otherwise the set waits ``deadline`` after the pivot arrived
  (wall clock), plus how much later the missing camera's frames typically
  arrive than the pivot camera's (:meth:`FrameSynchronizer.arrival_lag_s`): a
  correctly stamped camera behind a slow pose node is waited for and fused. A
  camera whose lag would make the wait exceed ``max_wait`` is waited for only
  the deadline, so a camera that cannot make it (or a dead one) never holds the
  others back. The set is then emitted with the views present, if there are at
  least ``min_views`` of them.
* **Stale cameras.** A camera that has sent nothing for ``stale_timeout`` is
  *stale* and no longer holds the others back; it rejoins with its next message.
  A camera counts as heard from at the newest arrival pushed so far, not at its
  own message's: a node reading its queues in turn reads a camera that just came
  back at once and the others' backlog behind it, and those cameras, being
  read, are not silent.
* **Clock offsets, from stamps.** A message delivered late can only look older
  than the other cameras' messages delivered with it, never newer. So a camera
  whose stamps run *ahead* of the newest stamps the other cameras have delivered
  (extrapolated by the wall time since they were delivered) by more than
  ``max_clock_offset``, for most of its recent messages, has a clock ahead of
  theirs. It takes a majority: the camera must be ahead of more than half of
  the rig's live cameras (itself counted), so two cameras can never outvote each
  other. Its frames are left out of frame sets (counted, reported) until it
  agrees again within half the bound. Its frames would otherwise meet the
  others' frames of another instant.

What stamps alone cannot tell: a camera whose clock is *behind* the others'
looks exactly like a camera whose frames arrive late, so it is treated as late
(waited for up to ``max_wait``, beyond that its messages are dropped as late and
counted); an offset of whole frame periods leaves the capture phase unchanged,
so its frames are grouped with the wrong capture; and a correctly stamped camera
whose every other camera arrives more than ``max_clock_offset`` later than it
looks ahead of them and is left out. A camera whose shutter sits half a frame
period from the rest's may be grouped with either neighbouring capture.

Time comes in as ``now_ns`` arguments (the node passes when each message reached
it, and its clock when it polls), so the behaviour is deterministic under test.
Every message that is not emitted is counted under a reason in
:attr:`FrameSynchronizer.counters`, and the reason is also queued as a
human-readable event (:meth:`FrameSynchronizer.pop_events`).
"""

from __future__ import annotations

import bisect
import collections
import math
import statistics
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

from .config_docs import attribute_docs
from .detections import Detections

# Samples kept per statistic (per camera, per pair of cameras).
LEARN_WINDOW = 30
# Samples a clock-offset verdict and an arrival lag need.
OFFSET_MIN_SAMPLES = 10
# Samples the frame period and a capture phase need: they only place the windows,
# and the first captures of a free-running rig are split until they are known.
PHASE_MIN_SAMPLES = 3
# Stamps kept per camera to find another camera's stamp of the same capture;
# they cover the lag of a late camera (about 2 s at 30 fps).
RECENT_STAMPS = 64


def _lower_quartile(values: Iterable[int]) -> int:
    """Lower quartile: a camera flagged on it is ahead in three messages out of four."""
    ordered = sorted(values)
    return ordered[len(ordered) // 4]


def _circular_mean_ns(deltas: Iterable[float], period_ns: int) -> float:
    """Mean of ``deltas`` on the circle of one frame period, in ``(-period/2, period/2]``.

    Phases of shutters half a period apart wrap around; a plain mean or median
    of such samples would mix the two sides.
    """
    k = 2 * math.pi / period_ns
    angles = [d * k for d in deltas]
    return math.atan2(sum(map(math.sin, angles)), sum(map(math.cos, angles))) / k


class _PhaseSamples:
    """Recent stamp differences between two cameras' frames of one capture, with the
    running sums of their circular mean (see :func:`_circular_mean_ns`; a full
    re-sum per message costs too much)."""

    def __init__(self) -> None:
        self.deltas = collections.deque[int](maxlen=LEARN_WINDOW)
        self._period_ns = 0
        self._sin = self._cos = 0.0

    def clear(self) -> None:
        self.deltas.clear()
        self._sin = self._cos = 0.0

    def add(self, delta_ns: int, period_ns: int) -> None:
        # Sums taken with a period within 1/1000 of the current one place a phase
        # within 1/1000 of half a period (17 us at 30 fps): not worth a re-sum.
        if abs(period_ns - self._period_ns) * 1000 > period_ns:
            self._period_ns = period_ns
            k = 2 * math.pi / period_ns
            self._sin = sum(math.sin(d * k) for d in self.deltas)
            self._cos = sum(math.cos(d * k) for d in self.deltas)
        k = 2 * math.pi / self._period_ns
        if len(self.deltas) == self.deltas.maxlen:
            self._sin -= math.sin(self.deltas[0] * k)
            self._cos -= math.cos(self.deltas[0] * k)
        self.deltas.append(delta_ns)
        self._sin += math.sin(delta_ns * k)
        self._cos += math.cos(delta_ns * k)

    def mean_ns(self) -> float | None:
        """Circular mean in ``(-period/2, period/2]``, once there are enough samples."""
        if len(self.deltas) < PHASE_MIN_SAMPLES:
            return None
        return math.atan2(self._sin, self._cos) * self._period_ns / (2 * math.pi)


class RigTiming:
    """What a rig's stamps and arrival times say about each camera.

    * frame period: median step between a camera's consecutive stamps, the rig's
      period being the median over cameras;
    * capture phase: circular mean, over recent captures, of the difference
      between a camera's stamp and another camera's nearest stamp (within one
      period), expressed against one reference camera and centred on the rig;
    * arrival delay: median of ``arrival - stamp``; only differences between
      cameras mean anything (the receiving clock need not be the cameras');
    * lead over another camera: how far a camera's stamp is ahead of the newest
      stamp the other camera had delivered, extrapolated to the same wall time.

    Args:
        cameras: camera names, in rig order.
        max_jump_ns: larger stamp differences between cameras are sources switching
            (one bag to the next), not timing, and are not learned.
    """

    def __init__(self, cameras: Sequence[str], max_jump_ns: int) -> None:
        self.cameras = list(cameras)
        self.max_jump_ns = int(max_jump_ns)
        self.period_ns: int | None = None
        self.phase_ns: dict[str, int] = dict.fromkeys(self.cameras, 0)
        window = LEARN_WINDOW
        self._steps = {c: collections.deque[int](maxlen=window) for c in self.cameras}
        self._camera_period: dict[str, float | None] = dict.fromkeys(self.cameras)
        self._recent: dict[str, list[int]] = {c: [] for c in self.cameras}
        # Keyed (a, b) with a before b in rig order: stamp of a - stamp of b, one capture.
        self._pairs = {
            (a, b): _PhaseSamples()
            for i, a in enumerate(self.cameras)
            for b in self.cameras[i + 1 :]
        }
        self._pair_phase: dict[tuple[str, str], float] = {}
        self._delay = {c: collections.deque[int](maxlen=window) for c in self.cameras}
        self._delay_median: dict[str, float | None] = dict.fromkeys(self.cameras)
        self._leads = {
            (c, o): collections.deque[int](maxlen=window)
            for c in self.cameras
            for o in self.cameras
            if c != o
        }
        # Newest stamp per camera and when it arrived.
        self.newest: dict[str, tuple[int, int] | None] = dict.fromkeys(self.cameras)

    def forget(self, cam: str) -> None:
        """Drop what was learned from ``cam`` (its stamps now come from another source)."""
        self._steps[cam].clear()
        self._camera_period[cam] = None
        self._recent[cam].clear()
        self._delay[cam].clear()
        self._delay_median[cam] = None
        self.newest[cam] = None
        for pair, samples in self._pairs.items():
            if cam in pair:
                samples.clear()
                self._pair_phase.pop(pair, None)
        for pair, samples in self._leads.items():
            if cam in pair:
                samples.clear()

    def observe(self, cam: str, stamp_ns: int, now_ns: int, untrusted: set[str]) -> None:
        """Learn from one message of ``cam``; cameras in ``untrusted`` (offset clocks,
        ``cam`` among them or not) neither get nor give capture phases."""
        delay = now_ns - stamp_ns
        for o in self.cameras:
            newest = self.newest[o]
            if o != cam and newest is not None:
                lead = (newest[1] - newest[0]) - delay
                if abs(lead) <= self.max_jump_ns:
                    self._leads[cam, o].append(lead)
        self._delay[cam].append(delay)
        if len(self._delay[cam]) >= OFFSET_MIN_SAMPLES:
            self._delay_median[cam] = statistics.median(self._delay[cam])
        newest = self.newest[cam]
        if newest is None or stamp_ns > newest[0]:
            if newest is not None:
                self._learn_step(cam, stamp_ns - newest[0])
            self.newest[cam] = (stamp_ns, now_ns)
        if cam not in untrusted:
            self._learn_phase(cam, stamp_ns, untrusted)
        recent = self._recent[cam]
        bisect.insort(recent, stamp_ns)
        if len(recent) > RECENT_STAMPS:
            del recent[0]

    @property
    def period_measured(self) -> bool:
        """Whether the period is a median of some camera's steps, not a first guess."""
        return any(p is not None for p in self._camera_period.values())

    def _learn_step(self, cam: str, step_ns: int) -> None:
        steps = self._steps[cam]
        steps.append(step_ns)
        if len(steps) >= PHASE_MIN_SAMPLES:
            self._camera_period[cam] = statistics.median(steps)
        periods = [p for p in self._camera_period.values() if p is not None]
        if periods:
            self.period_ns = max(1, round(statistics.median(periods)))
        else:
            # Until then the smallest step seen: a dropped frame only lengthens a step,
            # and a window from too long a period would merge two captures.
            self.period_ns = max(1, min(step_ns, self.period_ns or step_ns))

    def _learn_phase(self, cam: str, stamp_ns: int, untrusted: set[str]) -> None:
        period = self.period_ns
        if period is None:
            return
        for o in self.cameras:
            if o == cam or o in untrusted or not self._recent[o]:
                continue
            recent = self._recent[o]
            pos = bisect.bisect_left(recent, stamp_ns)
            nearest = min(recent[max(0, pos - 1) : pos + 1], key=lambda s: abs(s - stamp_ns))
            delta = stamp_ns - nearest
            # Farther than a period: o has not delivered this capture yet; its own
            # message will find this one.
            if abs(delta) < period:
                key, sign = ((cam, o), 1) if (cam, o) in self._pairs else ((o, cam), -1)
                samples = self._pairs[key]
                samples.add(sign * delta, period)
                mean = samples.mean_ns()
                if mean is not None:
                    self._pair_phase[key] = mean
        self._update_phases(untrusted)

    def _pair(self, a: str, b: str) -> float | None:
        """Phase of ``a`` minus phase of ``b``, if learned."""
        if (a, b) in self._pair_phase:
            return self._pair_phase[a, b]
        if (b, a) in self._pair_phase:
            return -self._pair_phase[b, a]
        return None

    def _update_phases(self, untrusted: set[str]) -> None:
        period = self.period_ns
        assert period is not None
        cams = [c for c in self.cameras if c not in untrusted]
        if not cams:
            return
        # The reference is the camera paired with most others (the first in rig order
        # among equals), so the phases stay put while no camera is added or lost.
        paired = dict.fromkeys(cams, 0)
        for a, b in self._pair_phase:
            if a in paired and b in paired:
                paired[a] += 1
                paired[b] += 1
        ref = max(cams, key=paired.__getitem__)
        relative = {ref: 0.0}
        for c in cams:
            phase = self._pair(c, ref)
            if phase is not None:
                relative[c] = phase
        centre = _circular_mean_ns(relative.values(), period)
        self.phase_ns = dict.fromkeys(self.cameras, 0)
        for c, phase in relative.items():
            self.phase_ns[c] = round((phase - centre + period / 2) % period - period / 2)

    def lags_ns(self, reference: Iterable[str]) -> dict[str, float | None]:
        """Median arrival delay of each camera beyond the earliest of ``reference``."""
        medians = self._delay_median
        known = [m for c in reference if (m := medians[c]) is not None]
        if not known:
            return dict.fromkeys(self.cameras)
        base = min(known)
        return {c: None if (m := medians[c]) is None else m - base for c in self.cameras}

    def leads_ns(self, cam: str, others: Iterable[str]) -> list[int]:
        """Lower quartile of ``cam``'s recent leads over each of ``others`` learned enough."""
        return [
            _lower_quartile(self._leads[cam, o])
            for o in others
            if o != cam and len(self._leads[cam, o]) >= OFFSET_MIN_SAMPLES
        ]


def capture_window_ns(timing: RigTiming, slop_ns: int, period_fraction: float) -> int:
    """Largest capture-time difference between two frames of one capture, given what
    ``timing`` learned: ``slop_ns`` until the frame period is known, then
    ``period_fraction`` of the period, never more than half of a measured one."""
    period = timing.period_ns
    if period is None:
        return slop_ns
    window = max(slop_ns, round(period_fraction * period))
    return min(window, period // 2) if timing.period_measured else window


@dataclass
class FrameSet:
    """One synchronised set of camera views, one capture of the rig.

    Attributes:
        stamp_ns: reference stamp of the set: the lower median of the view stamps,
            so it is the stamp of one of the source images and one camera with an
            offset clock cannot drag it (as the earliest stamp would); raised to
            1 ns after the previous set's stamp where the views of cameras with
            different capture phases would otherwise take it back.
        views: camera name -> detections of that camera, in rig order; each view
            keeps its own stamp (``views[cam].stamp_ns``), its camera's shutter time.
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


class FrameSynchronizer:
    """Synchroniser of N camera streams into one frame set per capture (see the module docstring).

    Args:
        cameras: camera names; frame-set views follow this order.
        slop_ns: largest capture-time difference between the views of one set
            until the frame period is learned, and the smallest after.
        deadline_ns: how long (wall clock) a window waits for a missing camera after
            its oldest message arrived, beyond that camera's learned arrival lag.
        stale_timeout_ns: a camera silent this long (wall clock) stops holding the
            others back until it publishes again.
        min_views: fewest views a set needs; smaller sets are dropped (counted).
        max_buffer: messages buffered per camera; the oldest is dropped beyond it.
            Keep it above ``max_wait`` times the frame rate.
        reset_jump_ns: a stamp this far behind the newest stamp of the same camera
            means the source restarted (a bag loop): buffers and history are cleared.
        max_clock_offset_ns: with three cameras or more, a camera whose stamps run
            this far ahead of most of the others' has a wrong clock: its messages
            are left out, counted and reported, until it agrees again within half
            of it.
        max_wait_ns: longest wall-clock wait for a camera whose frames typically
            arrive later than the others' (the deadline, if that is longer).
        slop_period_fraction: once the frame period is learned, the window grows to
            this fraction of it (at most 0.5, so it never reaches the next capture);
            0 keeps ``slop_ns``.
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
        max_wait_ns: int = 1_000_000_000,
        slop_period_fraction: float = 0.5,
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
        if not 0 <= slop_period_fraction <= 0.5:
            raise ValueError(
                f"slop_period_fraction must be in [0, 0.5], got {slop_period_fraction}"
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
        self.max_wait_ns = max(int(max_wait_ns), self.deadline_ns)
        self.slop_period_fraction = float(slop_period_fraction)
        self.counters: dict[str, int] = dict.fromkeys(COUNTER_NAMES, 0)
        # Bounded, so an owner that never reads them cannot make memory grow.
        self._events: collections.deque[tuple[str, str]] = collections.deque(maxlen=MAX_EVENTS)
        self._start_ns: int | None = None
        self._clear()

    def _clear(self) -> None:
        self._buffers: dict[str, list[_Pending]] = {c: [] for c in self.cameras}
        # Newest arrival pushed, and its value when each camera was last pushed.
        self._clock_ns: int | None = None
        self._heard_ns: dict[str, int | None] = dict.fromkeys(self.cameras)
        self._stale: dict[str, bool] = dict.fromkeys(self.cameras, False)
        # Capture times at or before the horizon belong to windows already emitted.
        self._horizon_ns: int | None = None
        self._last_stamp_ns: int | None = None
        self._grace_until_ns = -1
        # Also holds the newest stamp per camera: a camera jumping back past its own
        # history is a restart, while a camera whose clock is merely offset is not.
        self.timing = RigTiming(self.cameras, self.reset_jump_ns)
        self._lag_ns: dict[str, float | None] = dict.fromkeys(self.cameras)
        self._offset: dict[str, bool] = dict.fromkeys(self.cameras, False)

    # ------------------------------------------------------------------ input

    def push(self, det: Detections, now_ns: int, arrival_ns: int | None = None) -> list[FrameSet]:
        """Buffer one camera message; return the frame sets it completes, in stamp order.

        ``now_ns`` is the clock deadlines and staleness are judged on; ``arrival_ns``
        (default: ``now_ns``) is when the message arrived, which its window's wait and
        the camera's arrival lag are measured from. A node that reads its queues in
        turn passes a clock no later than the arrival its slowest queue was read up
        to (:class:`~muppet3d_ros.core.input_clock.InputClock`), so a camera read
        ahead of the others' backlog does not time their views out.
        """
        arrival = now_ns if arrival_ns is None else int(arrival_ns)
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
        newest = self.timing.newest[cam]
        if newest is not None and stamp < newest[0] - self.reset_jump_ns:
            self._reset(cam, stamp)
        elif newest is not None and stamp > newest[0] + self.reset_jump_ns:
            self.timing.forget(cam)  # a new source (the next bag): its history starts here
        if self._clock_ns is None or now_ns - self._clock_ns > self.stale_timeout_ns:
            # Every camera was silent (start-up, a paused source): none of them is
            # stale, so the first one back waits for the others up to the deadline.
            self._grace_until_ns = now_ns + self.deadline_ns
            self._stale = dict.fromkeys(self.cameras, False)
        self._clock_ns = now_ns if self._clock_ns is None else max(self._clock_ns, now_ns)
        # A late message still shows the camera is alive.
        self._heard_ns[cam] = self._clock_ns
        if self._stale[cam]:
            self._stale[cam] = False
            self._count("rejoined", f"camera {cam} publishes again and rejoins the sync")
        # Late and offset messages teach the timing too: that is how a late camera
        # comes to be waited for and an offset one is taken back.
        self.timing.observe(cam, stamp, arrival, {c for c, off in self._offset.items() if off})
        self._check_clock(cam)
        self._lag_ns = self.timing.lags_ns(c for c in self.cameras if not self._offset[c])
        if self._offset[cam]:
            self.counters["dropped_clock_offset"] += 1
            return self._drain(now_ns)
        if self._horizon_ns is not None and self._key(cam, stamp) <= self._horizon_ns:
            self._count(
                "dropped_late",
                f"dropped late {cam} message (stamp {stamp} ns): the window of its capture "
                f"was emitted already (up to {self._horizon_ns} ns). A camera whose frames "
                "always come later than the others' is waited for once its lag is learned, "
                f"up to 'max_wait_s' ({self.max_wait_ns * 1e-9:g} s)",
            )
            return []
        buf = self._buffers[cam]
        keys = [p.stamp_ns for p in buf]
        pos = bisect.bisect_right(keys, stamp)
        if buf and pos > 0 and buf[pos - 1].stamp_ns == stamp:
            self._count("dropped_duplicate", f"dropped second {cam} message with stamp {stamp}")
            return []
        buf.insert(pos, _Pending(stamp, arrival, det))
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
            c: float("inf") if t is None else (now_ns - t) * 1e-9 for c, t in self._heard_ns.items()
        }

    def arrival_lag_s(self) -> dict[str, float]:
        """Per camera, how much later (s) its frames typically arrive, against their
        stamps, than those of the camera that arrives earliest: processing and
        transport latency upstream, which the synchroniser waits for. Median over
        the recent messages; NaN until learned. A camera with an offset clock shows
        its offset here (negative when ahead)."""
        return {c: math.nan if lag is None else lag * 1e-9 for c, lag in self._lag_ns.items()}

    def capture_phases_s(self) -> dict[str, float]:
        """Per camera, the learned offset (s) of its stamps from the rig's capture
        instants: the shutter offsets of a free-running rig, plus any stamp bias."""
        return {c: phase * 1e-9 for c, phase in self.timing.phase_ns.items()}

    @property
    def window_ns(self) -> int:
        """Largest capture-time difference between the views of one set, now.

        Never more than half the frame period once a camera's period is
        measured: a wider window would put two captures of a fast camera (a
        100 fps rig and the 10 ms default slop) into one set.
        """
        return capture_window_ns(self.timing, self.slop_ns, self.slop_period_fraction)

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

    def _key(self, cam: str, stamp_ns: int) -> int:
        """Capture time of a ``cam`` stamp: the stamp less the camera's learned phase."""
        return stamp_ns - self.timing.phase_ns[cam]

    def _reset(self, cam: str, stamp: int) -> None:
        pending = sum(len(b) for b in self._buffers.values())
        newest = self.timing.newest[cam]
        self._events.append(
            (
                "resets",
                f"stamp of {cam} jumped back from {newest[0] if newest else None} to {stamp} ns "
                f"(more than {self.reset_jump_ns * 1e-9:g} s): source restarted, "
                f"synchroniser reset, {pending} buffered messages dropped",
            )
        )
        self.counters["resets"] += 1
        self.counters["dropped_reset"] += pending
        self._clear()

    def _check_clock(self, cam: str) -> None:
        """Flag ``cam``'s clock as offset, or clear the flag (see ``max_clock_offset_ns``)."""
        voters = [c for c in self.cameras if not (self._offset[c] or self._stale[c])]
        leads = self.timing.leads_ns(cam, voters)
        n = len(leads) + 1  # the camera itself votes against
        if not self._offset[cam]:
            ahead = [lead for lead in leads if lead > self.max_clock_offset_ns]
            if n >= 3 and 2 * len(ahead) > n:
                self._offset[cam] = True
                self._buffers[cam].clear()
                self._count(
                    "clock_offset_detected",
                    f"camera {cam}'s stamps run {statistics.median(ahead) * 1e-6:.0f} ms ahead "
                    f"of {len(ahead)} of the other {n - 1} cameras' (ahead of the newest "
                    "stamps they had delivered, which lateness cannot cause): its frames are "
                    "left out of frame sets until it agrees again; fix the camera's clock "
                    "(PTP/NTP) or its driver's stamps",
                )
        elif 2 * sum(lead > self.max_clock_offset_ns / 2 for lead in leads) <= n:
            self._offset[cam] = False
            self._events.append(("clock_offset_detected", f"camera {cam}'s clock agrees again"))

    def _update_stale(self, now_ns: int) -> None:
        assert self._start_ns is not None
        if now_ns < self._grace_until_ns:
            return
        for c in self.cameras:
            last = self._heard_ns[c]
            since = self._start_ns if last is None else last
            if not self._stale[c] and now_ns - since > self.stale_timeout_ns:
                self._stale[c] = True
                silent = f"{(now_ns - since) * 1e-9:.2f} s"
                self._count(
                    "went_stale",
                    f"camera {c} sent nothing for {silent}: marked stale, the other cameras "
                    "no longer wait for it"
                    if last is not None
                    else f"no message from camera {c} yet ({silent} since start-up): the other "
                    "cameras do not wait for it until it publishes",
                )

    def _wait_ns(self, pivot_cam: str, undecided: list[str]) -> int:
        """How long after the pivot arrived its window waits for the ``undecided`` cameras."""
        base = self._lag_ns[pivot_cam] or 0.0
        wait = self.deadline_ns
        for c in undecided:
            lag = self._lag_ns[c]
            if lag is not None:
                late = self.deadline_ns + max(0.0, lag - base)
                # A camera that cannot make it within max_wait is not waited for.
                if late <= self.max_wait_ns:
                    wait = max(wait, round(late))
        return wait

    def _drain(self, now_ns: int) -> list[FrameSet]:
        self._update_stale(now_ns)
        out: list[FrameSet] = []
        window = self.window_ns
        if self._horizon_ns is not None:
            # Learned phases move capture times a little: a buffered message may slip
            # back into a window already emitted.
            self._purge_horizon()
        while True:
            heads = {c: (self._key(c, b[0].stamp_ns), b[0]) for c, b in self._buffers.items() if b}
            if not heads:
                return out
            pivot_cam = min(heads, key=lambda c: (heads[c][0], heads[c][1].arrival_ns))
            pivot_key, pivot = heads[pivot_cam]
            end = pivot_key + window
            present = {c: p for c, (key, p) in heads.items() if key <= end}
            # Before the frame period is known (see the module docstring).
            past = end if self.timing.period_ns is not None else end + window
            undecided = [
                c
                for c in self.cameras
                if not (self._stale[c] or self._offset[c])
                and c not in present
                and not (c in heads and heads[c][0] > past)
            ]
            if undecided and now_ns - pivot.arrival_ns < self._wait_ns(pivot_cam, undecided):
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
            out.append(self._emit(present, end))

    def _emit(self, present: dict[str, _Pending], end_ns: int) -> FrameSet:
        self._horizon_ns = end_ns if self._horizon_ns is None else max(self._horizon_ns, end_ns)
        self._purge_horizon()
        views = {c: present[c].det for c in self.cameras if c in present}
        stamps = sorted(p.stamp_ns for p in present.values())
        stamp = stamps[(len(stamps) - 1) // 2]
        if self._last_stamp_ns is not None:
            stamp = max(stamp, self._last_stamp_ns + 1)
        self._last_stamp_ns = stamp
        missing = [c for c in self.cameras if c not in present]
        self.counters["emitted"] += 1
        self.counters["emitted_partial" if missing else "emitted_complete"] += 1
        return FrameSet(stamp, views, missing)

    def _purge_horizon(self) -> None:
        """Drop buffered messages an emitted window has overtaken (a second one per window)."""
        assert self._horizon_ns is not None
        for c, buf in self._buffers.items():
            n = 0
            while n < len(buf) and self._key(c, buf[n].stamp_ns) <= self._horizon_ns:
                n += 1
            if n:
                del buf[:n]
                self._count(
                    "dropped_duplicate",
                    f"dropped {n} {c} message(s) inside an already emitted window "
                    f"(ending {self._horizon_ns} ns): camera faster than the window allows",
                    n,
                )


# The fusion node's ``sync.*`` parameters (seconds) and their defaults.
SYNC_DEFAULTS = {
    "slop_s": 0.010,
    "deadline_s": 0.100,
    "stale_timeout_s": 1.0,
    "min_views": 2,
    "max_buffer": 60,
    "reset_jump_s": 1.0,
    "max_wait_s": 1.0,
    "slop_period_fraction": 0.5,
    "max_clock_offset_s": 0.2,
}


def sync_docs() -> dict[str, str]:
    """Description of each ``sync.*`` parameter, from :class:`FrameSynchronizer`'s arguments."""
    args = attribute_docs(FrameSynchronizer, "Args")
    out = {}
    for key in SYNC_DEFAULTS:
        ns = key.removesuffix("_s") + "_ns"
        out[key] = f"{args[ns]} (seconds)" if ns in args else args[key]
    return out


def synchronizer(cameras: Sequence[str], params: dict[str, Any]) -> FrameSynchronizer:
    """A synchroniser from the fusion node's ``sync`` parameters (seconds)."""
    s = {**SYNC_DEFAULTS, **params}
    return FrameSynchronizer(
        list(cameras),
        slop_ns=int(float(s["slop_s"]) * 1e9),
        deadline_ns=int(float(s["deadline_s"]) * 1e9),
        stale_timeout_ns=int(float(s["stale_timeout_s"]) * 1e9),
        min_views=int(s["min_views"]),
        max_buffer=int(s["max_buffer"]),
        reset_jump_ns=int(float(s["reset_jump_s"]) * 1e9),
        max_wait_ns=int(float(s["max_wait_s"]) * 1e9),
        slop_period_fraction=float(s["slop_period_fraction"]),
        max_clock_offset_ns=int(float(s["max_clock_offset_s"]) * 1e9),
    )
