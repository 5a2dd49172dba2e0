"""Playback timing and topic remapping for the bag player (no ROS needed).

A message recorded at log time ``t`` is due ``(t - begin) / rate`` seconds
after playback (or the current loop) started, ``begin`` being the bag's first
log time plus the start offset.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass

from muppet3d_ros.bag.reader import BagMessage, BagReader


def parse_remaps(items: Iterable[str]) -> dict[str, str]:
    """``["from:=to", ...]`` as a mapping; a malformed entry raises ``ValueError``."""
    out: dict[str, str] = {}
    for item in items:
        src, sep, dst = item.partition(":=")
        if not sep or not src.strip() or not dst.strip():
            raise ValueError(f"remap {item!r} is not 'from:=to' (e.g. '/cam0/image:=/image')")
        out[src.strip()] = dst.strip()
    return out


@dataclass(frozen=True)
class Timeline:
    """Where playback starts in the bag and how fast it runs."""

    begin_ns: int
    end_ns: int
    rate: float

    @classmethod
    def for_bag(cls, reader: BagReader, start_offset_s: float, rate: float) -> Timeline:
        """Timeline of ``reader`` skipping ``start_offset_s`` seconds, played at ``rate``."""
        if not rate > 0:
            raise ValueError(f"rate must be > 0 (got {rate}); 1.0 plays in real time")
        if start_offset_s < 0:
            raise ValueError(f"start_offset must be >= 0 s (got {start_offset_s})")
        begin = reader.start_ns + round(start_offset_s * 1e9)
        if reader.message_count and begin > reader.end_ns:
            length = (reader.end_ns - reader.start_ns) / 1e9
            raise ValueError(
                f"start_offset {start_offset_s} s is past the bag's end ({length:.3f} s)"
            )
        return cls(begin, reader.end_ns, float(rate))

    def due_s(self, stamp_ns: int) -> float:
        """Seconds after playback started at which a message of log time ``stamp_ns`` is due."""
        return (stamp_ns - self.begin_ns) / 1e9 / self.rate

    def bag_time_ns(self, elapsed_s: float) -> int:
        """Bag (log) time reached ``elapsed_s`` seconds after the start of playback."""
        return self.begin_ns + round(elapsed_s * self.rate * 1e9)

    @property
    def duration_s(self) -> float:
        """Length of the played part of the bag in bag seconds."""
        return max(0.0, (self.end_ns - self.begin_ns) / 1e9)


def latched_before(reader: BagReader, topics: Iterable[str], begin_ns: int) -> Iterator[BagMessage]:
    """The last message before ``begin_ns`` of each of ``topics`` (latched state to restore)."""
    wanted = list(topics)
    if not wanted or begin_ns <= reader.start_ns:
        return iter(())
    last: dict[str, BagMessage] = {}
    for msg in reader.messages(wanted, stop_ns=begin_ns):
        last[msg.topic] = msg
    return iter(sorted(last.values(), key=lambda m: m.stamp_ns))
