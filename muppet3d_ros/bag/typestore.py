"""rosbags typestore with the ROS 2 Jazzy types plus every ``muppet3d_ros`` message.

The project's own messages are registered from their ``.msg`` files, so bags
carry the exact definitions a ROS lab's ``ros2 bag play`` and Foxglove expect.
"""

from __future__ import annotations

import functools
import os
import sys
from pathlib import Path

from rosbags.typesys import Stores, get_types_from_msg, get_typestore
from rosbags.typesys.store import Typestore

MSG_PACKAGE = "muppet3d_ros"
_SOURCE_MSG_DIR = Path(__file__).resolve().parents[2] / "msg"


def _ament_msg_dir() -> Path | None:
    """The installed package's ``msg`` dir found through the ament index, if it is set up."""
    if not os.environ.get("AMENT_PREFIX_PATH"):
        return None
    try:
        from ament_index_python.packages import (
            PackageNotFoundError,
            get_package_share_directory,
        )
    except ImportError:
        return None
    try:
        return Path(get_package_share_directory(MSG_PACKAGE)) / "msg"
    except PackageNotFoundError:
        return None


def find_msg_dir() -> Path:
    """Directory holding the ``muppet3d_ros`` ``.msg`` files.

    Looked up in this order: the ament index (a sourced ROS workspace), the
    interpreter prefix the build installs into (``<prefix>/share/muppet3d_ros/msg``),
    then the source tree (``msg``).
    """
    candidates = [_ament_msg_dir(), Path(sys.prefix) / "share" / MSG_PACKAGE / "msg"]
    candidates.append(_SOURCE_MSG_DIR)
    for candidate in candidates:
        if candidate is not None and any(candidate.glob("*.msg")):
            return candidate
    searched = ", ".join(str(c) for c in candidates if c is not None)
    raise FileNotFoundError(
        f"no {MSG_PACKAGE} .msg files found (searched {searched}); "
        f"build and install the interface package in msg/ or run from the source tree"
    )


def msg_types(msg_dir: Path) -> dict:
    """Parsed rosbags type definitions of every ``.msg`` file in ``msg_dir``."""
    types: dict = {}
    for path in sorted(msg_dir.glob("*.msg")):
        name = f"{MSG_PACKAGE}/msg/{path.stem}"
        types.update(get_types_from_msg(path.read_text(encoding="utf-8"), name))
    return types


@functools.cache
def make_typestore() -> Typestore:
    """Jazzy typestore with ``muppet3d_ros`` registered (built once per process)."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(msg_types(find_msg_dir()))
    return store
