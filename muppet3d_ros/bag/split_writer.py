"""One rosbag2 bag written as several MCAP files, split by size or duration.

Laid out as ``ros2 bag record --max-bag-size/--max-bag-duration`` does: one
directory, files ``<name>_0.mcap``, ``<name>_1.mcap``, ... and one
``metadata.yaml`` listing them. Each file is a complete MCAP, closed when the
next one starts, so a crash loses at most the file being written.
"""

from __future__ import annotations

import shutil
from collections.abc import Sequence
from io import StringIO
from pathlib import Path

from rosbags.interfaces import Qos
from rosbags.typesys.store import Typestore
from ruamel.yaml import YAML

from muppet3d_ros.bag.writer import BagWriter

_META = "rosbag2_bagfile_information"


class SplitBagWriter:
    """Bag writer that starts a new file once ``max_bytes`` or ``max_duration_ns`` is reached.

    0 disables a limit. Topics added once are declared in every file.
    """

    def __init__(
        self,
        path: str | Path,
        typestore: Typestore | None = None,
        *,
        max_bytes: int = 0,
        max_duration_ns: int = 0,
    ) -> None:
        self.path = Path(path)
        self.path.mkdir(parents=True, exist_ok=False)
        self._typestore = typestore
        self._max_bytes = max_bytes
        self._max_duration_ns = max_duration_ns
        self._topics: dict[str, tuple[str, list[Qos] | None, bool]] = {}
        self._part_meta: list[dict] = []
        self.files: list[str] = []
        self.counts: dict[str, int] = {}
        self._part: BagWriter | None = None
        self._open_part()

    def _open_part(self) -> None:
        index = len(self.files)
        self.files.append(f"{self.path.name}_{index}.mcap")
        self._part = BagWriter(self.path / f".part_{index}", self._typestore).open()
        self._part_bytes = 0
        self._part_first_ns: int | None = None
        for topic, (msgtype, qos, latched) in self._topics.items():
            self._part.add_topic(topic, msgtype, latched, qos=qos)

    def _close_part(self) -> None:
        part, self._part = self._part, None
        assert part is not None
        part.close()
        self._part_meta.append(YAML(typ="safe").load(part.path / "metadata.yaml")[_META])
        (part.path / f"{part.path.name}.mcap").replace(self.path / self.files[-1])
        shutil.rmtree(part.path)

    def add_topic(
        self, topic: str, msgtype: str, latched: bool = False, *, qos: Sequence[Qos] | None = None
    ) -> None:
        """Declare a topic (see :meth:`BagWriter.add_topic`)."""
        assert self._part is not None, "bag already closed"
        self._part.add_topic(topic, msgtype, latched, qos=qos)
        self._topics.setdefault(topic, (msgtype, list(qos) if qos is not None else None, latched))
        self.counts.setdefault(topic, 0)

    def write_raw(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write serialised bytes, first starting a new file if a limit was reached."""
        assert self._part is not None, "bag already closed"
        if self._part_first_ns is not None and (
            (self._max_bytes and self._part_bytes >= self._max_bytes)
            or (self._max_duration_ns and stamp_ns - self._part_first_ns >= self._max_duration_ns)
        ):
            self._close_part()
            self._open_part()
        self._part.write_raw(topic, stamp_ns, data)
        self._part_bytes += len(data)
        if self._part_first_ns is None:
            self._part_first_ns = stamp_ns
        self.counts[topic] += 1

    def close(self) -> None:
        """Close the last file and write the bag's ``metadata.yaml``."""
        if self._part is None:
            return
        self._close_part()
        stream = StringIO()
        yaml = YAML(typ="safe")
        yaml.default_flow_style = False
        yaml.dump({_META: self._merged_metadata()}, stream)
        (self.path / "metadata.yaml").write_text(stream.getvalue(), encoding="utf-8")

    def _merged_metadata(self) -> dict:
        parts = self._part_meta
        files = []
        for name, meta in zip(self.files, parts, strict=True):
            entry = dict(meta["files"][0])
            entry["path"] = name
            files.append(entry)
        used = [m for m in parts if m["message_count"]] or parts[:1]
        start = min(m["starting_time"]["nanoseconds_since_epoch"] for m in used)
        end = max(
            m["starting_time"]["nanoseconds_since_epoch"] + m["duration"]["nanoseconds"]
            for m in used
        )
        topics = []
        for entry in parts[-1]["topics_with_message_count"]:
            name = entry["topic_metadata"]["name"]
            topics.append(
                {"topic_metadata": entry["topic_metadata"], "message_count": self.counts[name]}
            )
        return {
            **parts[-1],
            "relative_file_paths": list(self.files),
            "files": files,
            "starting_time": {"nanoseconds_since_epoch": start},
            "duration": {"nanoseconds": max(0, end - start)},
            "message_count": sum(self.counts.values()),
            "topics_with_message_count": topics,
        }
