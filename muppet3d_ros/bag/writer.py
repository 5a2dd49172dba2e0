"""rosbag2 MCAP writer: metadata version 9, ``ros2msg`` schemas embedded, QoS recorded.

Thin wrapper over ``rosbags.rosbag2.Writer`` that names topics instead of
connections and fills in the message definitions from our typestore, so the
bags play with ``ros2 bag play`` and open in Foxglove.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from types import TracebackType
from typing import Any

from rosbags.interfaces import Connection, Qos
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys.store import Typestore

from muppet3d_ros.bag.qos import make_qos
from muppet3d_ros.bag.typestore import make_typestore

METADATA_VERSION = 9


class BagWriter:
    """Write one rosbag2 bag directory (MCAP storage).

    Use as a context manager; the bag (MCAP summary and ``metadata.yaml``) is
    complete once the ``with`` block exits, normally or by an exception.
    """

    def __init__(self, path: str | Path, typestore: Typestore | None = None) -> None:
        """Prepare a new bag at ``path`` (a directory that must not exist yet)."""
        self.path = Path(path)
        self.typestore = typestore if typestore is not None else make_typestore()
        self._writer = Writer(
            self.path, version=METADATA_VERSION, storage_plugin=StoragePlugin.MCAP
        )
        self._connections: dict[str, Connection] = {}
        self.counts: dict[str, int] = {}

    def open(self) -> BagWriter:
        """Create the bag directory and MCAP file."""
        self._writer.open()
        return self

    def close(self) -> None:
        """Write the MCAP summary and ``metadata.yaml``."""
        self._writer.close()

    def __enter__(self) -> BagWriter:
        return self.open()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        # Close even on error: messages already written stay readable.
        self.close()

    def add_topic(
        self,
        topic: str,
        msgtype: str,
        latched: bool = False,
        *,
        qos: Sequence[Qos] | None = None,
        msgdef: str | None = None,
        rihs01: str | None = None,
    ) -> None:
        """Declare ``topic`` of ``msgtype`` (e.g. ``sensor_msgs/msg/Image``).

        ``qos`` overrides the offered profiles (a recorder passes the
        publishers' own); otherwise one profile, transient_local + reliable
        when ``latched``, reliable + volatile when not. ``msgdef``/``rihs01``
        give the definition for a type the typestore does not know.
        """
        known = self._connections.get(topic)
        if known is not None:
            if known.msgtype != msgtype:
                raise ValueError(
                    f"topic {topic!r} already added as {known.msgtype}, not {msgtype}; "
                    "one type per topic"
                )
            return
        if (msgdef is None or rihs01 is None) and msgtype not in self.typestore.fielddefs:
            raise ValueError(
                f"unknown message type {msgtype!r} for topic {topic!r}: register it in the "
                "typestore or pass msgdef and rihs01"
            )
        profiles = list(qos) if qos is not None else [make_qos(latched=latched)]
        self._connections[topic] = self._writer.add_connection(
            topic,
            msgtype,
            typestore=self.typestore,
            msgdef=msgdef,
            rihs01=rihs01,
            offered_qos_profiles=profiles,
        )
        self.counts[topic] = 0

    def write(self, topic: str, stamp_ns: int, msg: Any) -> None:
        """Serialise a rosbags message object to CDR and write it with log time ``stamp_ns``."""
        conn = self._connection(topic)
        data = self.typestore.serialize_cdr(msg, conn.msgtype)
        # rmw pads serialised messages to 4 bytes on the wire; doing the same here
        # makes a played and re-recorded bag byte-identical to this one.
        self.write_raw(topic, stamp_ns, bytes(data) + b"\0" * (-len(data) % 4))

    def write_raw(self, topic: str, stamp_ns: int, data: bytes | memoryview) -> None:
        """Write already serialised CDR bytes with log time ``stamp_ns``."""
        self._writer.write(self._connection(topic), int(stamp_ns), data)
        self.counts[topic] += 1

    def _connection(self, topic: str) -> Connection:
        try:
            return self._connections[topic]
        except KeyError:
            raise KeyError(
                f"topic {topic!r} not added to bag {self.path}; call add_topic first"
            ) from None
