"""rosbag2 reader: raw CDR messages in log-time order, each topic's recorded QoS and definition.

Reads bag directories (MCAP or sqlite3 storage, split files included) and bare
``.mcap`` files through ``rosbags``; no ROS installation needed.
"""

from __future__ import annotations

from collections.abc import Collection, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType
from typing import Any, NamedTuple

from rosbags.interfaces import ConnectionExtRosbag2, MessageDefinitionFormat, Qos
from rosbags.rosbag2 import Reader, ReaderError
from rosbags.serde import SerdeError
from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

from muppet3d_ros.bag.typestore import make_typestore


class BagError(RuntimeError):
    """A bag that cannot be opened or read, with what to fix in the message."""


class BagMessage(NamedTuple):
    """One recorded message, still serialised."""

    topic: str
    msgtype: str
    stamp_ns: int
    data: bytes


@dataclass(frozen=True)
class TopicInfo:
    """What the bag recorded about one topic."""

    name: str
    msgtype: str
    message_count: int
    qos: list[Qos] = field(default_factory=list)
    msgdef: str = ""
    msgdef_format: str = "ros2msg"
    rihs01: str = ""
    serialization_format: str = "cdr"


def _format_name(fmt: MessageDefinitionFormat) -> str:
    return {MessageDefinitionFormat.MSG: "ros2msg", MessageDefinitionFormat.IDL: "ros2idl"}.get(
        fmt, ""
    )


class BagReader:
    """Open a rosbag2 bag for reading; use as a context manager."""

    def __init__(self, path: str | Path, typestore: Typestore | None = None) -> None:
        """Open the bag directory or ``.mcap`` file at ``path``.

        Raises:
            BagError: the path is missing or not a readable rosbag2 bag.
        """
        self.path = Path(path)
        self._typestore = typestore
        if not self.path.exists():
            raise BagError(
                f"bag {self.path} does not exist; pass a rosbag2 directory or .mcap file"
            )
        try:
            self._reader = Reader(self.path)
            self._reader.open()
        except (ReaderError, OSError, ValueError, KeyError) as exc:
            raise BagError(
                f"cannot read bag {self.path}: {exc}; expected a rosbag2 directory with "
                "metadata.yaml (or a .mcap file) that was closed properly"
            ) from exc
        self.topics: dict[str, TopicInfo] = self._topic_infos()

    def _topic_infos(self) -> dict[str, TopicInfo]:
        infos: dict[str, TopicInfo] = {}
        for conn in self._reader.connections:
            ext = conn.ext
            qos = list(ext.offered_qos_profiles) if isinstance(ext, ConnectionExtRosbag2) else []
            fmt = ext.serialization_format if isinstance(ext, ConnectionExtRosbag2) else "cdr"
            previous = infos.get(conn.topic)
            if previous is not None:
                if previous.msgtype != conn.msgtype:
                    raise BagError(
                        f"bag {self.path}: topic {conn.topic} recorded with two types "
                        f"({previous.msgtype}, {conn.msgtype}); split it with a topic filter"
                    )
                infos[conn.topic] = TopicInfo(
                    **{
                        **previous.__dict__,
                        "message_count": previous.message_count + conn.msgcount,
                        "qos": previous.qos + [q for q in qos if q not in previous.qos],
                    }
                )
                continue
            infos[conn.topic] = TopicInfo(
                name=conn.topic,
                msgtype=conn.msgtype,
                message_count=conn.msgcount,
                qos=qos,
                msgdef=conn.msgdef.data,
                msgdef_format=_format_name(conn.msgdef.format),
                rihs01=conn.digest,
                serialization_format=fmt,
            )
        return infos

    @property
    def start_ns(self) -> int:
        """Log time of the first message (0 for an empty bag)."""
        return self._reader.start_time if self._reader.message_count else 0

    @property
    def end_ns(self) -> int:
        """Log time of the last message (0 for an empty bag)."""
        return self._reader.end_time - 1 if self._reader.message_count else 0

    @property
    def message_count(self) -> int:
        """Number of messages over all topics."""
        return self._reader.message_count

    def select(
        self, topics: Collection[str] | None = None, exclude: Collection[str] = ()
    ) -> list[str]:
        """Recorded topics kept by an include list (None: all) and an exclude list.

        Raises:
            BagError: an included topic is not in the bag.
        """
        if topics:
            missing = sorted(set(topics) - set(self.topics))
            if missing:
                raise BagError(
                    f"topics {missing} not in bag {self.path}; it has {sorted(self.topics)}"
                )
        chosen = set(topics) if topics else set(self.topics)
        return sorted(chosen - set(exclude))

    def messages(
        self,
        topics: Collection[str] | None = None,
        exclude: Collection[str] = (),
        start_ns: int | None = None,
        stop_ns: int | None = None,
    ) -> Iterator[BagMessage]:
        """Raw messages in log-time order, filtered by topic and log time (stop exclusive)."""
        keep = set(self.select(topics, exclude))
        conns = [c for c in self._reader.connections if c.topic in keep]
        if not conns:
            return
        for conn, stamp, data in self._reader.messages(conns, start=start_ns, stop=stop_ns):
            yield BagMessage(conn.topic, conn.msgtype, stamp, bytes(data))

    def decode(self, message: BagMessage) -> Any:
        """Deserialise one message with the project typestore."""
        store = self._typestore if self._typestore is not None else make_typestore()
        if message.msgtype in store.fielddefs and not self._redefined(message, store):
            try:
                return store.deserialize_cdr(message.data, message.msgtype)
            except SerdeError:
                pass  # recorded with an older definition of the type
        # A type this version does not define (the messages' earlier package
        # muppet3d_msgs) or defines differently: the bag carries its definition.
        try:
            return self._recorded_store(message).deserialize_cdr(message.data, message.msgtype)
        except Exception as exc:
            raise BagError(
                f"type {message.msgtype} of {message.topic} cannot be decoded with the "
                f"project's types nor with the bag's own definition: {exc}"
            ) from exc

    def _redefined(self, message: BagMessage, store: Typestore) -> bool:
        """Whether the bag recorded ``message``'s type with a definition other than ``store``'s.

        Data of another layout can deserialise without an error into wrong
        values, so the recorded definition's hash decides (cached per topic).
        """
        cache = self.__dict__.setdefault("_redefined_topics", {})
        if message.topic not in cache:
            info = self.topics[message.topic]
            recorded = info.rihs01 if info.rihs01.startswith("RIHS01_") else ""
            if not recorded and info.msgdef and info.msgdef_format == "ros2msg":
                try:
                    recorded = self._recorded_store(message).hash_rihs01(message.msgtype)
                except Exception:  # a definition rosbags cannot parse: try the project's
                    recorded = ""
            cache[message.topic] = bool(recorded) and recorded != store.hash_rihs01(message.msgtype)
        return cache[message.topic]

    def _recorded_store(self, message: BagMessage) -> Typestore:
        """A typestore with ``message``'s type as the bag recorded it (cached per topic)."""
        cache = self.__dict__.setdefault("_recorded_stores", {})
        if message.topic not in cache:
            info = self.topics[message.topic]
            store = get_typestore(Stores.ROS2_JAZZY)
            store.register(get_types_from_msg(info.msgdef, info.msgtype))
            cache[message.topic] = store
        return cache[message.topic]

    def close(self) -> None:
        """Release the bag files."""
        if self._reader.is_open:
            self._reader.close()

    def __enter__(self) -> BagReader:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()
