"""Anipose-style session folders: ``calibration.toml`` and one folder per camera.

::

    session/
      calibration.toml          Anipose calibration (any unit; see core/calibration.py)
      <camera>/                 one per camera, named as in the calibration
        <anything>.mp4|.avi     the camera's video (optional)
        predictions             optional, the first kind found of:
                                  *.slp           SLEAP labels or predictions
                                  *.analysis.h5   SLEAP analysis export
                                  *.h5            DeepLabCut table
                                  *.csv           DeepLabCut table

A camera needs a video or predictions; the folder's subfolders (calibration
images) are not looked into.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

from muppet3d_ros.core.calibration import CalibrationError, load_calibration
from muppet3d_ros.io.dlc import read_dlc
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.frames import VIDEO_SUFFIXES, VideoFrames
from muppet3d_ros.io.predictions import Predictions
from muppet3d_ros.io.session import CameraSource, Session, frame_rate, resolve_skeleton
from muppet3d_ros.io.sleap import read_analysis_h5, read_slp

CALIBRATION_FILE = "calibration.toml"

# (what a file's name ends with, reader), in order of preference: a SLEAP project
# exports its analysis file beside the .slp, and DeepLabCut its .csv beside the .h5.
PREDICTION_KINDS: tuple[tuple[str, Callable[[Path], Predictions]], ...] = (
    (".slp", read_slp),
    (".analysis.h5", read_analysis_h5),
    (".h5", read_dlc),
    (".csv", read_dlc),
)


def _one(files: list[Path], what: str, folder: Path) -> Path | None:
    if len(files) > 1:
        raise InputError(
            f"{folder}: several {what} files {[f.name for f in files]}; keep one per camera"
        )
    return files[0] if files else None


def find_predictions(folder: Path) -> Path | None:
    """The predictions file of a camera folder (see the module docstring), if any."""
    files = sorted(p for p in folder.iterdir() if p.is_file())
    for suffix, _ in PREDICTION_KINDS:
        # A kind earlier in the list that matched has returned, so ".h5" meets no analysis file.
        found = [p for p in files if p.name.endswith(suffix)]
        if found:
            return _one(found, suffix, folder)
    return None


def read_predictions(path: Path) -> Predictions:
    """Predictions from a file of any kind in :data:`PREDICTION_KINDS`, chosen by its name."""
    for suffix, reader in PREDICTION_KINDS:
        if path.name.endswith(suffix):
            return reader(path)
    raise InputError(
        f"{path}: unknown predictions format; expected one of {[s for s, _ in PREDICTION_KINDS]}"
    )


def read_anipose_session(
    folder: str | Path, skeleton: str | Path | None = None, fps: float | None = None
) -> Session:
    """Read an Anipose-style session folder (see the module docstring)."""
    folder = Path(folder)
    try:
        rig = load_calibration(folder / CALIBRATION_FILE)
    except CalibrationError as exc:
        raise InputError(str(exc)) from None
    missing = [c.name for c in rig if not (folder / c.name).is_dir()]
    if missing:
        present = sorted(p.name for p in folder.iterdir() if p.is_dir())
        raise InputError(
            f"{folder}: no folder for cameras {missing} of {CALIBRATION_FILE} (folders: "
            f"{present}); name each camera's folder as in the calibration"
        )
    videos: dict[str, VideoFrames] = {}
    raw: dict[str, Predictions] = {}
    for cam in rig:
        d = folder / cam.name
        video = _one(
            sorted(p for p in d.iterdir() if p.suffix.lower() in VIDEO_SUFFIXES), "video", d
        )
        if video is not None:
            videos[cam.name] = VideoFrames(video)
        found = find_predictions(d)
        if found is not None:
            raw[cam.name] = read_predictions(found)
        if video is None and found is None:
            raise InputError(
                f"{d}: neither a video ({'/'.join(VIDEO_SUFFIXES)}) nor predictions "
                f"({', '.join(s for s, _ in PREDICTION_KINDS)})"
            )
    first = next(iter(raw.values()), None)
    chosen = resolve_skeleton(
        skeleton,
        first.keypoint_names if first is not None else None,
        first.source if first is not None else str(folder),
    )
    rate, rate_from = frame_rate(fps, {n: v.fps for n, v in videos.items()}, str(folder))
    cameras = [
        CameraSource(
            cam,
            raw[cam.name].in_skeleton(chosen) if cam.name in raw else None,
            videos.get(cam.name),
        )
        for cam in rig
    ]
    return Session(folder, "anipose", rig, chosen, cameras, rate, rate_from)
