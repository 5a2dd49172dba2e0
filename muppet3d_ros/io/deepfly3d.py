"""DeepFly3D results: its 7-camera rig, 2D predictions and 3D points, read from its pickle.

DeepFly3D keeps the images of a recording as ``camera_<i>_img_<f>.jpg`` in one
folder and writes ``df3d_result*.pkl`` into ``df3d/`` inside it (or, in its
test data, into a sibling ``<folder>_df3d/``). The pickle is a plain dict of
numpy arrays:

- ``0`` .. ``6``: per camera ``R`` (3x3), ``tvec`` (3), ``intr`` (3x3 K) and
  ``distort`` (5, OpenCV order);
- ``points2d`` ``(7, frames, 38, 2)``: each camera's 2D points as ``(row, col)``
  divided by the image's ``(height, width)``; ``(0, 0)`` where not predicted;
- ``points3d`` ``(frames, 38, 3)``: the triangulated points after bundle adjustment;
- ``heatmap_confidence`` ``(7, frames, 19, 1)``: the network's confidence of the
  19 points of the side each camera sees;
- ``camera_ordering``: ``camera_ordering[i]`` is the camera whose images are the
  files ``camera_<i>_img_*`` (identity unless the rig was cabled otherwise).

Conventions, established on the DeepFly3D test recording (realdata/fly-7cam)
by projecting ``points3d`` into every camera and comparing with ``points2d``:
``R`` and ``tvec`` map the world into the camera (``x_cam = R @ x + tvec``);
``intr`` is an OpenCV camera matrix for pixels ``(col, row)`` = ``(x, y)``;
``tvec`` and ``points3d`` share one unit, millimetres (the cameras stand about
117 mm from the fly, a foreleg measures about 3 mm). Cameras 0-2 see the
fly's left side (points 0-18 of the 38), cameras 4-6 its right side (points
19-37); DeepFly3D fills in the other side's points of a camera with guesses
(hundreds of pixels off), and camera 3, in front, has no 2D points. Cameras 2
and 4, the most lateral ones, see neither the antenna nor the abdominal stripes
(points 15-18 of a side): camera 2 has none, and camera 4's land 340-600 px
from the 3D points (DeepFly3D's own skeleton says these two cannot see the
stripes). Only the points a camera sees are taken.
"""

from __future__ import annotations

import pickle
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from muppet3d_ros.core.calibration import CalibrationError, make_camera
from muppet3d_ros.core.camera import Rig
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.frames import ImageFiles, VideoFrames
from muppet3d_ros.io.predictions import Predictions
from muppet3d_ros.io.session import CameraSource, Session, frame_rate, resolve_skeleton

NUM_CAMERAS = 7
NUM_POINTS = 38
LEFT_CAMERAS = (0, 1, 2)
RIGHT_CAMERAS = (4, 5, 6)
SIDE_POINTS = NUM_POINTS // 2
LATERAL_CAMERAS = (2, 4)
HEAD_AND_ABDOMEN_FIRST = 15  # a side's antenna and three stripes follow its 15 leg points
UNIT_SCALE = 0.001  # metres per unit of tvec and points3d (millimetres)
IMAGE_PATTERN = r"camera_{cam}_img_(\d+)\.(?:jpg|jpeg|png)"


@dataclass
class DeepFly3DResult:
    """What a DeepFly3D pickle holds, in this project's units and conventions.

    Attributes:
        rig: cameras ``camera_0`` .. ``camera_6`` (metres, world = DeepFly3D's frame).
        predictions: per camera, the 2D points of its own side (in DeepFly3D's 38-point
            order, named by ``keypoint_names``), one instance per frame.
        images: per camera, its image files.
        image_folder: the folder holding them.
        points3d: ``(frames, 38, 3)`` DeepFly3D's 3D points in metres.
        source: the pickle.
    """

    rig: Rig
    predictions: dict[str, Predictions]
    images: dict[str, ImageFiles]
    image_folder: Path
    points3d: np.ndarray
    source: Path


def _first_point_seen(camera: int) -> int | None:
    """First of the 19 points of the side ``camera`` sees (None: the front camera, no side)."""
    if camera in LEFT_CAMERAS:
        return 0
    if camera in RIGHT_CAMERAS:
        return SIDE_POINTS
    return None


def find_result(path: Path) -> tuple[Path, Path]:
    """The result pickle and the image folder of a DeepFly3D recording at ``path``.

    ``path`` is the pickle itself, the image folder (results in ``df3d/``), or a
    folder holding ``<images>/`` and ``<images>_df3d/``.
    """
    if path.is_file():
        folder = path.parent
        images = folder.parent if folder.name == "df3d" else folder
        if folder.name.endswith("_df3d"):
            images = folder.with_name(folder.name[: -len("_df3d")])
        return path, images
    places = [(path, path), (path / "df3d", path)]
    places += [(d, d.with_name(d.name[: -len("_df3d")])) for d in sorted(path.glob("*_df3d"))]
    places += [(d, d.parent) for d in sorted(path.glob("*/df3d"))]
    for folder, images in places:
        found = sorted(folder.glob("df3d_result*.pkl"))
        if not found:
            continue
        # DeepFly3D's test data keeps df3d_result.pkl beside partial _2d/_3d copies.
        exact = [p for p in found if p.name == "df3d_result.pkl"]
        if len(found) > 1 and not exact:
            raise InputError(
                f"{folder}: several DeepFly3D results {[p.name for p in found]}; "
                "pass the one to import as the session path"
            )
        return (exact or found)[0], images
    raise InputError(
        f"{path}: no df3d_result*.pkl in it, in df3d/, in *_df3d/ or in */df3d/; "
        "is this a DeepFly3D recording?"
    )


def _load_pickle(path: Path) -> dict:
    try:
        with path.open("rb") as f:
            result = pickle.load(f)
    except (OSError, pickle.UnpicklingError, EOFError) as exc:
        raise InputError(f"{path}: not a readable pickle ({exc})") from exc
    missing = [k for k in (*range(NUM_CAMERAS), "points2d", "camera_ordering") if k not in result]
    if not isinstance(result, dict) or missing:
        raise InputError(
            f"{path}: no {missing} entries; expected DeepFly3D's df3d_result with the camera "
            "calibration (run its bundle adjustment) and points2d"
        )
    shape = np.shape(result["points2d"])
    if len(shape) != 4 or shape[0] != NUM_CAMERAS or shape[2] != NUM_POINTS or shape[3] != 2:
        raise InputError(
            f"{path}: points2d has shape {shape}; expected ({NUM_CAMERAS}, frames, {NUM_POINTS}, "
            "2) of DeepFly3D's 7-camera, 38-point fly"
        )
    return result


def read_deepfly3d(path: str | Path, keypoint_names: tuple[str, ...]) -> DeepFly3DResult:
    """Read a DeepFly3D recording (see :func:`find_result` for ``path``).

    ``keypoint_names`` names DeepFly3D's 38 points in its order (the pickle has
    no names): a skeleton's keypoints, of which there must be 38.
    """
    if len(keypoint_names) != NUM_POINTS:
        raise InputError(
            f"DeepFly3D predicts {NUM_POINTS} points in a fixed order, but the skeleton has "
            f"{len(keypoint_names)} ({list(keypoint_names)}); use --skeleton fly or a "
            f"{NUM_POINTS}-point skeleton in DeepFly3D's order"
        )
    pickle_path, image_folder = find_result(Path(path))
    result = _load_pickle(pickle_path)
    ordering = [int(c) for c in np.asarray(result["camera_ordering"]).ravel()]
    if sorted(ordering) != list(range(NUM_CAMERAS)):
        raise InputError(f"{pickle_path}: camera_ordering {ordering} is not a permutation of 0..6")
    names = [f"camera_{c}" for c in range(NUM_CAMERAS)]
    images = {
        names[cam]: ImageFiles.matching(image_folder, IMAGE_PATTERN.format(cam=read))
        for read, cam in enumerate(ordering)
    }
    cameras = []
    try:
        for c, name in enumerate(names):
            entry = result[c]
            width, height = images[name].size
            cameras.append(
                make_camera(
                    f"{pickle_path} camera {c}",
                    name=name,
                    width=width,
                    height=height,
                    K=entry["intr"],
                    dist=entry["distort"],
                    R=entry["R"],
                    t=np.asarray(entry["tvec"], dtype=np.float64).ravel() * UNIT_SCALE,
                )
            )
    except (CalibrationError, KeyError) as exc:
        raise InputError(f"{pickle_path}: camera calibration unusable: {exc}") from exc
    rig = Rig(cameras, world_frame="world")

    points2d = np.asarray(result["points2d"], dtype=np.float64)
    frames = np.arange(points2d.shape[1])
    heat = result.get("heatmap_confidence")
    predictions = {}
    for c, cam in enumerate(rig):
        # (row, col) of the image's (height, width) -> pixels (x, y).
        xy = points2d[c][..., ::-1] * (cam.width, cam.height)
        conf = np.zeros(xy.shape[:2])
        seen = np.zeros(NUM_POINTS, dtype=bool)
        first = _first_point_seen(c)
        if first is not None:
            side = slice(first, first + SIDE_POINTS)
            seen[side] = True
            if c in LATERAL_CAMERAS:
                seen[first + HEAD_AND_ABDOMEN_FIRST : side.stop] = False
            conf[:, side] = 1.0 if heat is None else np.asarray(heat, np.float64)[c, ..., 0]
        xy[~(seen & (points2d[c] != 0).any(axis=-1))] = np.nan
        predictions[cam.name] = Predictions(
            keypoint_names, frames, xy[:, None], conf[:, None], f"{pickle_path} camera {c}"
        )
    points3d = np.asarray(result.get("points3d", np.full((len(frames), NUM_POINTS, 3), np.nan)))
    return DeepFly3DResult(
        rig, predictions, images, image_folder, points3d * UNIT_SCALE, pickle_path
    )


def deepfly3d_session(
    path: str | Path, skeleton: str | Path | None = None, fps: float | None = None
) -> Session:
    """A DeepFly3D recording as a :class:`~muppet3d_ros.io.session.Session`.

    The skeleton is ``fly`` unless one is given. Image files carry no frame
    rate: ``fps``, else that of the ``camera_<i>.mp4`` videos DeepFly3D keeps
    beside them (which may be a made-up rate: say ``fps`` where it is known).
    """
    chosen = resolve_skeleton(skeleton or "fly", None, str(path))
    result = read_deepfly3d(path, chosen.keypoints)
    videos = {p.name: VideoFrames(p).fps for p in sorted(result.image_folder.glob("camera_*.mp4"))}
    rate, rate_from = frame_rate(fps, videos, str(result.source))
    cameras = [
        CameraSource(cam, result.predictions[cam.name], result.images[cam.name])
        for cam in result.rig
    ]
    return Session(result.source, "deepfly3d", result.rig, chosen, cameras, rate, rate_from)
