"""Real detections for tests, from the recordings in ../shared/realdata, read by the importer.

``mouse_bag`` is what ``muppet3d import`` makes of sleap-anipose's minimal
session (one mouse, 4 cameras, its proofread SLEAP labels as detections, no
images); ``mouse_views`` gives the same frames as :class:`Detections`, tracked
(the one mouse is track 1), for feeding nodes directly.
"""

from __future__ import annotations

from functools import cache
from pathlib import Path

import numpy as np
from realdata import REALDATA

from muppet3d_ros.core.camera import Rig
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.io.session import Session, load_session
from muppet3d_ros.io.session_bag import write_session_bag

MOUSE = REALDATA / "mouse-4cam"
MOUSE_CAMERAS = ("back", "mid", "side", "top")


@cache
def _mouse_session() -> Session:
    return load_session(MOUSE, "mouse", None)


def mouse_bag(path: Path, frames: int | None = None) -> Rig:
    """The minimal session's labels as a bag at ``path``, without images; returns the rig."""
    session = _mouse_session()
    write_session_bag(session, path, images=False, max_frames=frames)
    return session.rig


def mouse_views(frames: int) -> tuple[Rig, list[dict[str, Detections]]]:
    """The rig and, for each of the first ``frames`` frames, every camera's tracked detections."""
    session = _mouse_session()
    out = []
    for f in range(frames):
        views = {}
        for source in session.cameras:
            det = source.predictions.detections(f, source.camera, session.stamp_ns(f))
            det.track_ids = np.ones(len(det), dtype=np.int64)
            det.confirmed = np.ones(len(det), dtype=bool)
            views[source.camera.name] = det
        out.append(views)
    return session.rig, out
