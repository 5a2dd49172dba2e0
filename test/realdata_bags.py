"""Bags of real detections for tests, made from the recordings in ../shared/realdata.

``mouse_bag`` writes what ``muppet3d import`` makes of sleap-anipose's minimal
session (one mouse, 4 cameras): the Anipose calibration on the latched
calibration topic, and per camera and video frame a ``Detection2DArray`` of
the SLEAP analysis file's instance (keypoints in the labelling's node order,
NaN and confidence 0 where a node is missing; an empty message where the
mouse is not labelled), stamped at 30 frames per second. ``mouse_views``
gives the same as :class:`Detections`, tracked (the one mouse is track 1).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np

from muppet3d_ros.bag.messages import CALIBRATION_TOPIC, MessageBuilder, detections_topic
from muppet3d_ros.bag.writer import BagWriter
from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.sim.sequence import boxes_from_keypoints

REALDATA = Path(__file__).resolve().parents[2] / "shared" / "realdata"
MOUSE = REALDATA / "mouse-4cam"
MOUSE_CAMERAS = ("back", "mid", "side", "top")
FRAME_NS = 1_000_000_000 // 30
T0_NS = 1_000_000_000


def sleap_analysis(path: Path) -> tuple[tuple[str, ...], np.ndarray, np.ndarray, np.ndarray]:
    """Node names, ``(F, N, K, 2)`` points, ``(F, N, K)`` point scores, ``(F, N)`` scores."""
    with h5py.File(path, "r") as f:
        names = tuple(n.decode() for n in f["node_names"][:])
        points = np.transpose(f["tracks"][:], (3, 0, 2, 1))  # tracks x xy x nodes x frames
        point_scores = np.transpose(f["point_scores"][:], (2, 0, 1))
        scores = np.transpose(f["instance_scores"][:], (1, 0))
    return names, points, point_scores, scores


def mouse_views(frames: int | None = None, names_of: dict[str, list] | None = None):
    """The rig and, per video frame, each camera's :class:`Detections` of the SLEAP labels.

    ``names_of`` replaces the keypoint names a camera declares (a camera running
    another model).
    """
    rig = load_calibration(MOUSE / "calibration.toml")
    labels = {
        cam: sleap_analysis(MOUSE / cam / f"minimal_{cam}_proofread.analysis.h5")
        for cam in MOUSE_CAMERAS
    }
    count = len(labels[MOUSE_CAMERAS[0]][1]) if frames is None else frames
    out = []
    for f in range(count):
        stamp = T0_NS + f * FRAME_NS
        views = {}
        for cam, (names, points, point_scores, scores) in labels.items():
            camera = rig[cam]
            seen = np.isfinite(points[f]).all(axis=-1)
            present = seen.any(axis=-1)
            conf = np.where(seen, np.clip(point_scores[f], 0, 1), 0)[..., None]
            size = (camera.width, camera.height)
            views[cam] = Detections(
                boxes_from_keypoints(points[f][present], seen[present], *size),
                np.clip(scores[f][present], 0, 1),
                np.concatenate([points[f], conf], axis=-1)[present],
                track_ids=np.ones(int(present.sum()), dtype=np.int64),
                confirmed=np.ones(int(present.sum()), dtype=bool),
                stamp_ns=stamp,
                camera=cam,
                frame_id=camera.frame_id,
                image_size=size,
                keypoint_names=tuple((names_of or {}).get(cam, names)),
            )
        out.append(views)
    return rig, out


def mouse_bag(path: Path, frames: int | None = None, names_of: dict[str, list] | None = None):
    """The minimal session's labels as a bag at ``path`` (see :func:`mouse_views`); the rig."""
    rig, views = mouse_views(frames, names_of)
    build = MessageBuilder()
    with BagWriter(path) as bag:
        bag.add_topic(CALIBRATION_TOPIC, "muppet3d_ros/msg/RigCalibration", latched=True)
        bag.write(CALIBRATION_TOPIC, T0_NS, build.rig_calibration(T0_NS, rig))
        for cam in MOUSE_CAMERAS:
            bag.add_topic(detections_topic(cam), "muppet3d_ros/msg/Detection2DArray")
        for frame in views:
            for cam, det in frame.items():
                # Untracked, as a detector publishes them: the pipeline tracks.
                det.track_ids[:] = -1
                det.confirmed[:] = False
                bag.write(detections_topic(cam), det.stamp_ns, build.detections(det))
    return rig
