"""Camera frames grouped by capture for one consumer (a pose model), shed as whole sets.

A model that cannot keep up with the cameras has to leave frames out. Leaving
out frames of single cameras at random hands the fusion frame sets that miss a
view here and there; leaving out whole captures (the same instant on every
camera) keeps every set that is processed complete, and a consumer can count
exactly which instants were skipped.

:class:`FrameSetQueue` groups incoming frames (one per camera) into capture
sets on their capture times, as the fusion's synchroniser does
(:class:`~muppet3d_ros.core.sync.RigTiming`): each camera's stamps less its
learned shutter phase, within ``slop`` until the frame period is learned and
within half a period after, so free-running cameras whose shutters lie further
apart than ``slop`` still make one set per capture. The consumer takes the
oldest set that is *ready*: complete, or overtaken by a newer complete set (so
its missing frames will never come), or older than ``wait`` (a camera that
dropped a frame must not hold the others). At most ``max_waiting`` ready sets
wait besides the one still forming; beyond that the oldest sets are shed whole
and returned to the caller, so the latency stays bounded. Time comes in as
arguments, so the behaviour is deterministic under test.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

from .sync import RigTiming, capture_window_ns

# A stamp jump this large between cameras is a source switching, not timing.
MAX_TIMING_JUMP_NS = 1_000_000_000


@dataclass
class CaptureSet:
    """Frames of one capture: camera -> item (a message), with the stamp that opened the set
    and the capture time the set is grouped on."""

    stamp_ns: int
    first_arrival_ns: int
    capture_ns: int
    items: dict[str, Any] = field(default_factory=dict)
    stamps: dict[str, int] = field(default_factory=dict)


class FrameSetQueue:
    """Frames in, whole capture sets out; see the module docstring.

    Args:
        cameras: the cameras served; a set holding one frame of each is complete.
        slop_ns: largest capture-time difference between two frames of one capture
            until the frame period is learned, and the smallest after.
        wait_ns: longest wait for the missing frames of an incomplete set.
        max_waiting: ready sets allowed to wait while the consumer is busy.
    """

    def __init__(
        self, cameras: Sequence[str], slop_ns: int, wait_ns: int, max_waiting: int = 1
    ) -> None:
        if not cameras or slop_ns < 0 or wait_ns < 0 or max_waiting < 1:
            raise ValueError(
                "FrameSetQueue needs cameras, slop_ns >= 0, wait_ns >= 0 and max_waiting >= 1 "
                f"(got {list(cameras)}, {slop_ns}, {wait_ns}, {max_waiting})"
            )
        self.cameras = list(cameras)
        self.slop_ns = int(slop_ns)
        self.wait_ns = int(wait_ns)
        self.max_waiting = int(max_waiting)
        self.timing = RigTiming(self.cameras, MAX_TIMING_JUMP_NS)
        self._sets: list[CaptureSet] = []
        self._taken_ns: int | None = None
        self.late = 0

    def __len__(self) -> int:
        return len(self._sets)

    def complete(self, s: CaptureSet) -> bool:
        return len(s.items) == len(self.cameras)

    def add(self, camera: str, stamp_ns: int, item: Any, now_ns: int) -> list[CaptureSet]:
        """Queue one frame; returns the sets shed to make room for it (oldest first).

        A frame of an instant already handed to the consumer (or shed) is counted
        in :attr:`late` and dropped: its set went on without it.
        """
        self.timing.observe(camera, stamp_ns, now_ns, set())
        capture = stamp_ns - self.timing.phase_ns.get(camera, 0)
        window = capture_window_ns(self.timing, self.slop_ns, 0.5)
        if self._taken_ns is not None and capture <= self._taken_ns + window:
            self.late += 1
            return []
        target = next(
            (
                s
                for s in self._sets
                if abs(s.capture_ns - capture) <= window and camera not in s.items
            ),
            None,
        )
        if target is None:
            target = CaptureSet(stamp_ns, now_ns, capture)
            self._sets.append(target)
            self._sets.sort(key=lambda s: s.capture_ns)
        target.items[camera] = item
        target.stamps[camera] = stamp_ns
        shed: list[CaptureSet] = []
        while len(self._sets) > self.max_waiting + 1:
            shed.append(self._pop(0))
        return shed

    def take(self, now_ns: int) -> CaptureSet | None:
        """The oldest ready set, removed from the queue; ``None`` while none is ready."""
        if not self._sets:
            return None
        head = self._sets[0]
        overtaken = any(self.complete(s) for s in self._sets[1:])
        if self.complete(head) or overtaken or now_ns - head.first_arrival_ns >= self.wait_ns:
            return self._pop(0)
        return None

    def next_deadline_ns(self) -> int | None:
        """When the oldest set becomes ready by waiting (``None`` with nothing queued)."""
        return self._sets[0].first_arrival_ns + self.wait_ns if self._sets else None

    def _pop(self, index: int) -> CaptureSet:
        s = self._sets.pop(index)
        taken = s.capture_ns
        self._taken_ns = taken if self._taken_ns is None else max(self._taken_ns, taken)
        return s
