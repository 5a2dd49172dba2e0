"""What to simulate: a :class:`Scenario` (plain data, deterministic from its seed).

Animal ids are ``1..n_animals`` (as in ``SimSequence.ids``). By default every
animal is present for the whole run; ``entries`` limits chosen animals to a
time window, so late entries and exits can be scripted; ``absences`` take an
animal out of every camera's sight for a window, during which it keeps moving,
so it comes back elsewhere (a known group whose members hide now and then).
``dropouts`` silences
a camera for a window (no images, no detections). Times are seconds from the
first frame; a frame at time ``t`` belongs to a window when
``start <= t < end``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field


@dataclass
class Scenario:
    """Parameters of one simulated recording.

    Attributes:
        n_animals: number of pigeons (ids 1..n_animals).
        duration_s: length of the run, seconds (``round(duration_s * fps)`` frames).
        fps: frame rate, Hz.
        n_cameras: cameras in the rig (see :func:`.rig.make_rig`).
        width, height: image size, pixels.
        seed: seeds the rig, the motion and (by default) the detection noise.
        entries: ``(animal_id, t_enter, t_exit)``: the animal is present only
            for ``t_enter <= t < t_exit`` (``math.inf`` for "until the end").
        absences: ``(animal_id, t_start, t_end)``: the animal is out of sight
            (no images, detections or ground truth of it) during the window; it
            keeps walking meanwhile, ignored by the others (repeatable per animal).
        dropouts: ``(camera_name, t_start, t_end)``: the camera delivers nothing
            during the window.
        crowding: > 1 shrinks the floor area the birds may use by this factor
            (denser groups, more occlusion); 1 = the whole 2 m x 1.5 m arena.
        shutter_offsets_s: per camera, when its shutter opens relative to the
            nominal frame instant, seconds (cameras without a common trigger); each
            view shows the birds at its own shutter instant. Empty: all at 0.
        stamp_jitter_s: standard deviation of per-camera header-stamp jitter,
            seconds (clock and transport jitter; the images still show the
            shutter instant).
        start_ns: stamp of the first frame, nanoseconds.
    """

    n_animals: int = 10
    duration_s: float = 10.0
    fps: float = 30.0
    n_cameras: int = 4
    width: int = 640
    height: int = 360
    seed: int = 0
    entries: list[tuple[int, float, float]] = field(default_factory=list)
    absences: list[tuple[int, float, float]] = field(default_factory=list)
    dropouts: list[tuple[str, float, float]] = field(default_factory=list)
    crowding: float = 1.0
    shutter_offsets_s: list[float] = field(default_factory=list)
    stamp_jitter_s: float = 0.0
    start_ns: int = 1_700_000_000_000_000_000

    def __post_init__(self) -> None:
        problems = []
        if self.n_animals < 0:
            problems.append(f"n_animals={self.n_animals} must be >= 0")
        if not self.fps > 0:
            problems.append(f"fps={self.fps} must be > 0")
        if not self.duration_s > 0:
            problems.append(f"duration_s={self.duration_s} must be > 0")
        if self.n_cameras < 1:
            problems.append(f"n_cameras={self.n_cameras} must be >= 1")
        if not self.crowding >= 1:
            problems.append(f"crowding={self.crowding} must be >= 1")
        for kind, windows in (("entry", self.entries), ("absence", self.absences)):
            for animal, t0, t1 in windows:
                if not 1 <= animal <= self.n_animals:
                    problems.append(f"{kind} for animal {animal}: ids are 1..{self.n_animals}")
                if not t0 < t1:
                    problems.append(f"{kind} for animal {animal}: start {t0} must be < end {t1}")
        names = {f"cam{k}" for k in range(self.n_cameras)}
        for cam, t0, t1 in self.dropouts:
            if cam not in names:
                problems.append(f"dropout of {cam!r}: cameras are {sorted(names)}")
            if not t0 < t1:
                problems.append(f"dropout of {cam!r}: t_start {t0} must be < t_end {t1}")
        problems += self._shutter_problems()
        if problems:
            raise ValueError("invalid Scenario: " + "; ".join(problems))

    def _shutter_problems(self) -> list[str]:
        offsets = self.shutter_offsets_s
        if offsets and len(offsets) != self.n_cameras:
            return [f"shutter_offsets_s has {len(offsets)} values for {self.n_cameras} cameras"]
        # Beyond half a period a shutter belongs to the neighbouring frame.
        if self.fps > 0 and any(not abs(o) < 0.5 / self.fps for o in offsets):
            return [f"shutter_offsets_s {offsets} must lie within half a frame period"]
        return []

    @property
    def n_frames(self) -> int:
        """Number of frames, at least 1."""
        return max(1, round(self.duration_s * self.fps))

    def present_window(self, animal: int) -> tuple[float, float]:
        """``(t_enter, t_exit)`` of an animal id (the last entry for it wins)."""
        window = (-math.inf, math.inf)
        for a, t0, t1 in self.entries:
            if a == animal:
                window = (t0, t1)
        return window
