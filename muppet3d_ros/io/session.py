"""A recording of another lab as one object: rig, skeleton, and per camera its images and 2D poses.

:func:`load_session` reads a folder in any supported layout
(:mod:`.anipose`, :mod:`.deepfly3d`); :mod:`.session_bag` writes the result
as a bag. Frames of all cameras are synchronised (frame ``i`` of every camera
shows one instant), stamped ``start_ns + i / fps``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from muppet3d_ros.core.camera import Camera, Rig
from muppet3d_ros.core.keypoints import (
    Skeleton,
    SkeletonError,
    load_skeleton,
    shipped_skeleton_with,
    shipped_skeletons,
)
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.frames import ImageFiles, VideoFrames
from muppet3d_ros.io.predictions import Predictions

#: Relative difference of two cameras' frame rates beyond which they do not record together.
RATE_TOLERANCE = 1e-3


@dataclass
class CameraSource:
    """One camera of a session: its calibration, and its images and/or predictions."""

    camera: Camera
    predictions: Predictions | None = None
    images: VideoFrames | ImageFiles | None = None

    def __post_init__(self) -> None:
        cam = self.camera
        if self.images is not None and tuple(self.images.size) != (cam.width, cam.height):
            raise InputError(
                f"camera {cam.name!r}: images are {self.images.size[0]}x{self.images.size[1]} "
                f"but the calibration says {cam.width}x{cam.height}; calibrate at the recording's "
                "resolution or record at the calibration's"
            )

    @property
    def frame_count(self) -> int:
        """Frames of this camera: its images', else those its predictions cover."""
        if self.images is not None:
            return self.images.frame_count
        return self.predictions.frame_count if self.predictions is not None else 0


@dataclass
class Session:
    """A synchronised multi-camera recording, ready to be written as a bag.

    Attributes:
        source: the folder or file it was read from.
        layout: ``"anipose"`` or ``"deepfly3d"``.
        rig: the calibrated cameras (metres).
        skeleton: the keypoints every camera's predictions are ordered by.
        cameras: one entry per rig camera, in rig order.
        fps: frames per second; ``fps_from`` says where it came from.
        start_ns: stamp of frame 0.
    """

    source: Path
    layout: str
    rig: Rig
    skeleton: Skeleton
    cameras: list[CameraSource]
    fps: float
    fps_from: str
    start_ns: int = 0

    @property
    def frame_count(self) -> int:
        return max((c.frame_count for c in self.cameras), default=0)

    def stamp_ns(self, frame: int) -> int:
        """Stamp of frame ``frame``, the same for every camera."""
        return self.start_ns + round(frame * 1e9 / self.fps)


def resolve_skeleton(
    requested: str | Path | None, names: Sequence[str] | None, source: str
) -> Skeleton:
    """The skeleton to import with: ``requested`` (a name or a file), else the shipped one
    whose keypoints are exactly ``names``.

    Raises:
        InputError: ``requested`` cannot be loaded, or no shipped skeleton has ``names``.
    """
    if requested:
        try:
            return load_skeleton(str(requested))
        except SkeletonError as exc:
            raise InputError(str(exc)) from None
    found = shipped_skeleton_with(names) if names is not None else None
    if found is not None:
        return found
    raise InputError(
        f"{source}: keypoint names {list(names or [])} are not those of any shipped skeleton "
        f"({shipped_skeletons()}); write a skeleton YAML with them (see "
        "muppet3d_ros/skeletons/mouse.yaml) and pass it with --skeleton FILE"
    )


#: Frame rates below this in a video's header are not a camera's (see :func:`frame_rate`).
MIN_VIDEO_FPS = 1.0


def frame_rate(fps: float | None, videos: Mapping[str, float], source: str) -> tuple[float, str]:
    """The session's frame rate and where it came from: ``fps`` if given, else the videos'.

    Raises:
        InputError: no rate is known, or the cameras' videos disagree.
    """
    if fps is not None:
        if not (math.isfinite(fps) and fps > 0):
            raise InputError(f"--fps {fps}: the frame rate must be a positive number")
        return float(fps), "--fps"
    rates = {name: r for name, r in videos.items() if math.isfinite(r) and r > 0}
    if not rates:
        raise InputError(
            f"{source}: no video gives a frame rate (image files and predictions carry none); "
            "pass the recording's rate with --fps"
        )
    slow = {name: r for name, r in rates.items() if r < MIN_VIDEO_FPS}
    if slow:
        # DeepFly3D's videos of a 100 fps recording say 0.2 fps: a preview's rate, not
        # the cameras'; frames stamped seconds apart would retire every identity.
        raise InputError(
            f"{source}: the videos say {slow} frames per second, below any camera's "
            f"{MIN_VIDEO_FPS} fps; pass the recording's rate with --fps (DeepFly3D: 100)"
        )
    lo, hi = min(rates.values()), max(rates.values())
    if hi > lo * (1 + RATE_TOLERANCE):
        raise InputError(
            f"{source}: the cameras' videos have different frame rates {rates}; synchronised "
            "cameras share one: pass it with --fps"
        )
    name = next(iter(rates))
    return rates[name], f"the video of {name}"


def load_session(
    path: str | Path, skeleton: str | Path | None = None, fps: float | None = None
) -> Session:
    """Read the recording at ``path``: an Anipose-style session folder (``calibration.toml``
    beside one folder per camera) or a DeepFly3D recording.

    ``skeleton`` (a shipped name or a YAML file) orders the keypoints; by default
    the shipped skeleton with the predictions' keypoint names (DeepFly3D: ``fly``).
    ``fps`` overrides the videos' frame rate (needed where there are no videos).
    """
    from muppet3d_ros.io.anipose import CALIBRATION_FILE, read_anipose_session
    from muppet3d_ros.io.deepfly3d import deepfly3d_session, find_result

    path = Path(path)
    if not path.exists():
        raise InputError(f"{path} does not exist; give a session folder")
    if (path / CALIBRATION_FILE).is_file():
        return read_anipose_session(path, skeleton, fps)
    try:
        find_result(path)
    except InputError as exc:
        raise InputError(
            f"{path}: neither an Anipose-style session (no {CALIBRATION_FILE}) nor a DeepFly3D "
            f"recording ({exc})"
        ) from None
    return deepfly3d_session(path, skeleton, fps)
