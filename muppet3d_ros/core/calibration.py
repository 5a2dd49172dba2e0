"""Load, validate and save camera-rig calibrations.

These sources are read by :func:`load_calibration`, chosen from the path and,
for ``.yaml``/``.yml``/``.xml``, the content:

``*.yaml`` / ``*.yml`` -- our own schema, metres throughout::

    world_frame: world            # frame the extrinsics refer to (default "world")
    up: [0, 0, 1]                 # optional: the up axis in that frame
    floor_m: 0.0                  # optional: the floor's height along up (file units)
    cameras:
      - name: cam0                # unique; also the camera's topic namespace
        frame_id: cam0_optical_frame   # optional, default <name>_optical_frame
        width: 1920               # image size, pixels
        height: 1080
        K: [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]
        dist: [k1, k2, p1, p2, k3]     # OpenCV model; 0, 4, 5 or 8 coefficients
        R: [[...], [...], [...]]  # world-to-camera rotation, or instead
        # rvec: [rx, ry, rz]      # the same rotation as a Rodrigues vector
        t: [tx, ty, tz]           # world-to-camera translation, metres

  ``x_cam = R @ x_world + t``. ``config/calibration_example.yaml`` is a complete
  example.

``*.toml`` -- Anipose ``calibration.toml``: sections ``[cam_N]`` with ``name``,
  ``size = [w, h]``, ``matrix``, ``distortions``, ``rotation`` (Rodrigues) and
  ``translation``. Anipose keeps the calibration board's unit, usually
  millimetres. The scale to metres is, in order: the ``unit_scale`` argument,
  ``[metadata] unit_scale`` (metres per file unit, written by
  :func:`save_calibration`), else 0.001 (millimetres) with a logged note.
  ``[metadata] up`` and ``floor_m`` declare the up axis and floor, as in YAML.

a directory -- a 3D-POP sequence (or its ``CalibrationInfo`` folder) holding
  ``{Trial}-Cam{k}-Intrinsics.p`` = pickle ``(K 3x3, dist 1x5)`` and
  ``{Trial}-Cam{k}-Extrinsics.p`` = pickle ``(rvec, tvec)``, world to camera
  in millimetres (``unit_scale`` default 0.001), in the Vicon world (z up,
  floor at 0). Cameras are named
  ``cam{k}``; the image size is 3840x2160 unless ``image_size`` says otherwise.

OpenCV FileStorage (``%YAML:1.0`` with ``!!opencv-matrix`` nodes, or ``.xml``)
-- read with ``cv2.FileStorage`` (:mod:`muppet3d_ros.core.calibration_formats`
lists the key names taken), metres unless ``unit_scale`` says otherwise.

A ``camera_calibration_parsers`` YAML (what ``camera_info_url`` points to)
holds one camera's intrinsics only: a camera entry of our YAML refers to it
with ``intrinsics: cam0.yaml`` (relative to the rig file) beside its ``R`` or
``rvec`` and ``t``.

Every camera is validated; problems raise :class:`CalibrationError` naming the
file, the camera and the field, and saying how to fix it.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import pickle
import re
import tomllib
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from muppet3d_ros.core.camera import Camera, Rig
from muppet3d_ros.core.world import WorldFrame

log = logging.getLogger(__name__)

#: Largest deviation of ``R.T @ R`` from identity (and of ``det R`` from 1) accepted.
ROTATION_TOLERANCE = 1e-6
#: 3D-POP image size (width, height) in pixels.
POP3D_IMAGE_SIZE = (3840, 2160)
#: Metres per unit assumed for Anipose files without ``[metadata] unit_scale``.
ANIPOSE_DEFAULT_UNIT_SCALE = 0.001


class CalibrationError(ValueError):
    """A calibration that cannot be used, with where and how to fix it."""


def _err(source: str, camera: str | None, field: str | None, problem: str) -> CalibrationError:
    where = source
    if camera is not None:
        where += f": camera {camera!r}"
    if field is not None:
        where += f": field {field!r}"
    return CalibrationError(f"{where}: {problem}")


def _array(value: Any, shape: tuple[int, ...], source: str, cam: str, field: str) -> np.ndarray:
    """``value`` as a finite float64 array of ``shape`` (a flat one of that size is accepted)."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise _err(source, cam, field, f"is not numeric ({exc}); give a list of numbers") from None
    if arr.shape != shape:
        if arr.size == math.prod(shape) and arr.ndim <= 2:
            arr = arr.reshape(shape)
        else:
            raise _err(source, cam, field, f"has shape {arr.shape}; expected {shape}")
    if not np.isfinite(arr).all():
        raise _err(
            source, cam, field, "contains NaN or infinite values; every entry must be finite"
        )
    return arr


def _positive_int(value: Any, source: str, cam: str, field: str) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer, float)):
        raise _err(source, cam, field, f"is {value!r}; expected a positive whole number of pixels")
    if not (math.isfinite(value) and value == int(value) and value > 0):
        raise _err(source, cam, field, f"is {value!r}; expected a positive whole number of pixels")
    return int(value)


def make_camera(
    source: str,
    name: Any,
    width: Any,
    height: Any,
    K: Any,
    dist: Any,
    t: Any,
    R: Any = None,
    rvec: Any = None,
    frame_id: Any = "",
) -> Camera:
    """Validate raw calibration fields of one camera and build it.

    Exactly one of ``R`` (3x3) and ``rvec`` (Rodrigues, 3) gives the rotation.
    ``source`` names where the fields came from, for error messages.

    Raises:
        CalibrationError: naming ``source``, the camera and the field at fault.
    """
    if not isinstance(name, str) or not name:
        raise _err(source, None, "name", f"is {name!r}; every camera needs a non-empty name")
    if not isinstance(frame_id, str):
        raise _err(source, name, "frame_id", f"is {frame_id!r}; expected a string")
    w = _positive_int(width, source, name, "width")
    h = _positive_int(height, source, name, "height")
    K = _array(K, (3, 3), source, name, "K")
    if K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0 or K[2, 2] != 1:
        raise _err(
            source,
            name,
            "K",
            f"is not upper triangular with K[2][2] = 1 (got {K.tolist()}); "
            "expected [[fx, 0, cx], [0, fy, cy], [0, 0, 1]]",
        )
    if K[0, 1] != 0:
        raise _err(
            source,
            name,
            "K",
            f"has skew K[0][1] = {K[0, 1]}; OpenCV's undistortion ignores skew, so it must be 0 "
            "(recalibrate without a skew term)",
        )
    if not (K[0, 0] > 0 and K[1, 1] > 0):
        raise _err(source, name, "K", f"focal lengths fx={K[0, 0]}, fy={K[1, 1]} must be positive")
    d = np.asarray(dist if dist is not None else [], dtype=object).ravel()
    d = _array(d.tolist(), (d.size,), source, name, "dist")
    if d.size not in (0, 4, 5, 8):
        raise _err(
            source,
            name,
            "dist",
            f"has {d.size} coefficients; OpenCV's model takes 4, 5 or 8 "
            "(k1, k2, p1, p2[, k3[, k4, k5, k6]])",
        )
    if (R is None) == (rvec is None):
        raise _err(source, name, "R", "give exactly one of 'R' (3x3) and 'rvec' (Rodrigues)")
    if R is not None:
        R = _array(R, (3, 3), source, name, "R")
        ortho = float(np.abs(R.T @ R - np.eye(3)).max())
        det = float(np.linalg.det(R))
        if ortho > ROTATION_TOLERANCE or abs(det - 1) > ROTATION_TOLERANCE:
            raise _err(
                source,
                name,
                "R",
                f"is not a rotation (|R^T R - I| = {ortho:.3g}, det = {det:.9g}); "
                "it must be orthonormal with determinant +1 to 1e-6 -- re-orthonormalise it "
                "or give 'rvec' instead",
            )
    else:
        R = cv2.Rodrigues(_array(rvec, (3,), source, name, "rvec"))[0]
    t = _array(t, (3,), source, name, "t")
    return Camera(name=name, width=w, height=h, K=K, dist=d, R=R, t=t, frame_id=frame_id)


def _make_rig(
    cameras: list[Camera], world_frame: Any, source: str, world: WorldFrame | None = None
) -> Rig:
    if not cameras:
        raise _err(source, None, "cameras", "no cameras found; a rig needs at least one")
    if not isinstance(world_frame, str) or not world_frame:
        raise _err(source, None, "world_frame", f"is {world_frame!r}; expected a frame name")
    names = [c.name for c in cameras]
    dupes = sorted({n for n in names if names.count(n) > 1})
    if dupes:
        raise _err(source, dupes[0], "name", f"duplicate camera names {dupes}; rename them")
    return Rig(cameras, world_frame, world or WorldFrame())


def _declared_world(entry: Mapping[str, Any], source: str, scale: float) -> WorldFrame:
    """The ``up`` axis and ``floor_m`` (file units) a calibration declares; unknown where absent."""
    up = entry.get("up")
    floor = entry.get("floor_m")
    if up is None and floor is None:
        return WorldFrame()
    try:
        return WorldFrame(
            None if up is None else np.asarray(up, dtype=np.float64),
            None if floor is None else float(floor) * scale,
            f"declared by {source}",
        )
    except (TypeError, ValueError) as exc:
        raise _err(source, None, "up/floor_m", f"{exc}; give up: [x, y, z], floor_m: h") from None


def _require(entry: Mapping[str, Any], key: str, source: str, cam: str | None) -> Any:
    if key not in entry:
        raise _err(source, cam, key, f"is missing; add it (present keys: {sorted(entry)})")
    return entry[key]


# --- our YAML ---------------------------------------------------------------------------------


def _pose_only(source: str, entry: Mapping[str, Any], scale: float) -> dict[str, Any]:
    """The validated pose of a camera entry without ``K`` (intrinsics from ``camera_info``)."""
    # make_camera owns the rotation and translation checks; placeholder intrinsics
    # let it run them, and only the pose of the result is kept.
    cam = make_camera(
        source,
        name=entry.get("name"),
        width=1,
        height=1,
        K=np.eye(3),
        dist=[],
        t=_require(entry, "t", source, entry.get("name")),
        R=entry.get("R"),
        rvec=entry.get("rvec"),
        frame_id=entry.get("frame_id", ""),
    )
    return {"R": cam.R, "t": cam.t * scale, "frame_id": entry.get("frame_id", "")}


def _read_yaml(
    path: Path, unit_scale: float | None
) -> tuple[list[Camera], dict[str, dict[str, Any]], str, list[str], WorldFrame]:
    """Complete cameras, poses of cameras without ``K``, world frame, camera order, up/floor."""
    source = str(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except yaml.YAMLError as exc:
        raise _err(source, None, None, f"is not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise _err(source, None, None, "must be a mapping with 'cameras' (see calibration.py)")
    entries = _require(doc, "cameras", source, None)
    if not isinstance(entries, list):
        raise _err(source, None, "cameras", "must be a list of camera mappings")
    scale = 1.0 if unit_scale is None else float(unit_scale)
    cameras = []
    poses: dict[str, dict[str, Any]] = {}
    order: list[str] = []
    for i, entry in enumerate(entries):
        if not isinstance(entry, dict):
            raise _err(source, f"#{i}", None, "must be a mapping of calibration fields")
        name = entry.get("name", f"#{i}")
        order.append(name)
        if "intrinsics" in entry:
            from muppet3d_ros.core.calibration_formats import camera_from_intrinsics_file

            cameras.append(camera_from_intrinsics_file(path, entry, scale))
            continue
        if "K" not in entry:
            poses[name] = _pose_only(source, entry, scale)
            continue
        fields = {
            k: _require(entry, k, source, name) for k in ("name", "width", "height", "K", "t")
        }
        cam = make_camera(
            source,
            dist=entry.get("dist", []),
            R=entry.get("R"),
            rvec=entry.get("rvec"),
            frame_id=entry.get("frame_id", ""),
            **fields,
        )
        cam.t = cam.t * scale
        cameras.append(cam)
    world = _declared_world(doc, source, scale)
    return cameras, poses, doc.get("world_frame", "world"), order, world


def _load_yaml(path: Path, unit_scale: float | None) -> Rig:
    cameras, poses, world_frame, _, world = _read_yaml(path, unit_scale)
    if poses:
        raise _err(
            str(path),
            sorted(poses)[0],
            "K",
            "is missing; add it, or run the fusion node, which takes the intrinsics of "
            f"cameras without K from their camera_info topics (cameras without K: {sorted(poses)})",
        )
    return _make_rig(cameras, world_frame, str(path), world)


def _trimmed_dist(cam: Camera) -> list[float]:
    """The shortest OpenCV coefficient list equal to the camera's distortion."""
    d = cam.dist
    n = 8 if np.any(d[5:]) else 5
    return [float(v) for v in d[:n]]


def _world_fields(world: WorldFrame, unit_scale: float) -> dict[str, Any]:
    """``up`` and ``floor_m`` (file units) for a file, where known."""
    out: dict[str, Any] = {}
    if world.up is not None:
        out["up"] = [float(v) for v in world.up]
    if world.floor_m is not None:
        out["floor_m"] = world.floor_m / unit_scale
    return out


def _save_yaml(rig: Rig, path: Path) -> None:
    doc = {
        "world_frame": rig.world_frame,
        **_world_fields(rig.world, 1.0),
        "cameras": [
            {
                "name": c.name,
                "frame_id": c.frame_id,
                "width": c.width,
                "height": c.height,
                "K": c.K.tolist(),
                "dist": _trimmed_dist(c),
                "R": c.R.tolist(),
                "t": c.t.tolist(),
            }
            for c in rig
        ],
    }
    path.write_text(
        "# Camera rig calibration; schema in muppet3d_ros/core/calibration.py. Metres.\n"
        + yaml.safe_dump(doc, sort_keys=False, default_flow_style=None)
    )


# --- Anipose TOML -----------------------------------------------------------------------------


def _load_toml(path: Path, unit_scale: float | None) -> Rig:
    source = str(path)
    try:
        doc = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise _err(source, None, None, f"is not valid TOML: {exc}") from None
    meta = doc.get("metadata", {})
    if unit_scale is None:
        if isinstance(meta, dict) and "unit_scale" in meta:
            unit_scale = float(meta["unit_scale"])
        else:
            unit_scale = ANIPOSE_DEFAULT_UNIT_SCALE
            log.info(
                "%s: no [metadata] unit_scale; assuming translations in millimetres "
                "(pass unit_scale, metres per unit, if the board used another unit)",
                source,
            )
    if not (math.isfinite(unit_scale) and unit_scale > 0):
        raise _err(source, None, "unit_scale", f"is {unit_scale!r}; expected metres per unit > 0")
    sections = sorted(
        (k for k in doc if re.fullmatch(r"cam_\d+", k)), key=lambda k: int(k.split("_")[1])
    )
    cameras = []
    for key in sections:
        entry = doc[key]
        name = entry.get("name", key)
        if entry.get("fisheye", False):
            raise _err(source, name, "fisheye", "fisheye cameras are not supported; recalibrate")
        size = _require(entry, "size", source, name)
        if not (isinstance(size, list) and len(size) == 2):
            raise _err(source, name, "size", f"is {size!r}; expected [width, height]")
        cam = make_camera(
            source,
            name=name if isinstance(name, str) else str(name),
            width=size[0],
            height=size[1],
            K=_require(entry, "matrix", source, name),
            dist=_require(entry, "distortions", source, name),
            rvec=_require(entry, "rotation", source, name),
            t=_require(entry, "translation", source, name),
        )
        cam.t = cam.t * unit_scale
        cameras.append(cam)
    world = _declared_world(meta if isinstance(meta, dict) else {}, source, unit_scale)
    return _make_rig(cameras, "world", source, world)


def _toml_value(value: Any) -> str:
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, (list, tuple)):
        return "[ " + ", ".join(_toml_value(v) for v in value) + " ]"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    # repr round-trips a double exactly and is valid TOML for finite values.
    return repr(float(value))


def _save_toml(rig: Rig, path: Path, unit_scale: float) -> None:
    lines = []
    for i, c in enumerate(rig):
        fields = {
            "name": c.name,
            "size": [c.width, c.height],
            "matrix": c.K.tolist(),
            "distortions": _trimmed_dist(c),
            "rotation": c.rvec.tolist(),
            "translation": (c.t / unit_scale).tolist(),
        }
        lines.append(f"[cam_{i}]")
        lines += [f"{k} = {_toml_value(v)}" for k, v in fields.items()]
        lines.append("")
    lines += ["[metadata]", f"unit_scale = {_toml_value(unit_scale)}"]
    lines += [f"{k} = {_toml_value(v)}" for k, v in _world_fields(rig.world, unit_scale).items()]
    lines.append("")
    path.write_text("\n".join(lines))


# --- 3D-POP -----------------------------------------------------------------------------------


def _latin1_encode(text: str, encoding: str = "latin1") -> bytes:
    """``_codecs.encode`` as protocols 0-2 use it for ``bytes`` (latin-1 text), nothing else."""
    if encoding.replace("-", "").replace("_", "").lower() not in ("latin1", "iso88591"):
        raise pickle.UnpicklingError(f"refusing to decode bytes with codec {encoding!r}")
    return text.encode("latin1")


class _NumpyUnpickler(pickle.Unpickler):
    """Unpickles plain containers and numpy arrays only, so a calibration file cannot run code.

    The globals are those numpy 1.x and 2.x pickles name for arrays, matrices, dtypes and
    scalars under every protocol (0-5: ``_frombuffer`` is protocol 5's, the latin-1
    ``bytes`` constructor that of protocols 0-2).
    """

    _ALLOWED = frozenset(
        {
            ("numpy", "ndarray"),
            ("numpy", "dtype"),
            ("numpy", "matrix"),
            ("numpy.matrixlib.defmatrix", "matrix"),
            ("numpy.core.multiarray", "_reconstruct"),
            ("numpy._core.multiarray", "_reconstruct"),
            ("numpy.core.multiarray", "scalar"),
            ("numpy._core.multiarray", "scalar"),
            ("numpy.core.numeric", "_frombuffer"),
            ("numpy._core.numeric", "_frombuffer"),
            ("builtins", "tuple"),
            ("builtins", "list"),
        }
    )

    def find_class(self, module: str, name: str) -> Any:
        if (module, name) == ("_codecs", "encode"):
            return _latin1_encode
        if (module, name) not in self._ALLOWED:
            raise pickle.UnpicklingError(f"refusing to load {module}.{name}")
        return super().find_class(module, name)


def _read_pickle(path: Path, cam: str) -> Any:
    try:
        with path.open("rb") as f:
            return _NumpyUnpickler(f, encoding="latin1").load()
    except (OSError, pickle.UnpicklingError, EOFError, ValueError) as exc:
        raise _err(str(path), cam, None, f"cannot be read as a calibration pickle: {exc}") from None


def _pair(obj: Any, path: Path, cam: str, what: str) -> tuple[Any, Any]:
    if isinstance(obj, (tuple, list)) and len(obj) == 2:
        return obj[0], obj[1]
    raise _err(str(path), cam, None, f"expected a pickled pair {what}; got {type(obj).__name__}")


def _load_pop3d(
    path: Path, unit_scale: float | None, trial: str | None, image_size: tuple[int, int]
) -> Rig:
    folder = path / "CalibrationInfo" if (path / "CalibrationInfo").is_dir() else path
    found: dict[str, dict[int, Path]] = {}
    for f in folder.glob("*-Cam*-Intrinsics.p"):
        m = re.fullmatch(r"(.+)-Cam(\d+)-Intrinsics\.p", f.name)
        if m:
            found.setdefault(m.group(1), {})[int(m.group(2))] = f
    if not found:
        raise _err(
            str(folder),
            None,
            None,
            "no '{Trial}-Cam{k}-Intrinsics.p' files; give a .yaml, a .toml or a 3D-POP "
            "sequence directory",
        )
    if trial is None:
        if len(found) > 1:
            raise _err(str(folder), None, "trial", f"holds trials {sorted(found)}; pick one")
        trial = next(iter(found))
    if trial not in found:
        raise _err(str(folder), None, "trial", f"no trial {trial!r}; found {sorted(found)}")
    scale = 0.001 if unit_scale is None else float(unit_scale)
    cameras = []
    for k, intr_path in sorted(found[trial].items()):
        name = f"cam{k}"
        extr_path = folder / f"{trial}-Cam{k}-Extrinsics.p"
        if not extr_path.exists():
            raise _err(str(extr_path), name, None, "is missing; each camera needs both pickles")
        K, dist = _pair(_read_pickle(intr_path, name), intr_path, name, "(K, dist)")
        rvec, tvec = _pair(_read_pickle(extr_path, name), extr_path, name, "(rvec, tvec)")
        cam = make_camera(
            f"{intr_path} + {extr_path.name}",
            name=name,
            width=image_size[0],
            height=image_size[1],
            K=K,
            dist=dist,
            rvec=rvec,
            t=tvec,
        )
        cam.t = cam.t * scale
        cameras.append(cam)
    # 3D-POP's world is its Vicon system's: z up, the floor at 0.
    vicon = WorldFrame(np.array([0.0, 0.0, 1.0]), 0.0, "3D-POP's Vicon world")
    return _make_rig(cameras, "world", str(folder), vicon)


# --- public API -------------------------------------------------------------------------------


def load_calibration(
    path: str | Path,
    unit_scale: float | None = None,
    *,
    trial: str | None = None,
    image_size: tuple[int, int] = POP3D_IMAGE_SIZE,
) -> Rig:
    """Load a rig from our YAML, an Anipose TOML or a 3D-POP sequence directory.

    Args:
        path: ``.yaml``/``.yml``, ``.toml`` or a directory (see the module docstring).
        unit_scale: metres per translation unit in the file; defaults: YAML 1, Anipose
            ``[metadata] unit_scale`` or 0.001, 3D-POP 0.001.
        trial: 3D-POP trial name, needed only when a directory holds several.
        image_size: 3D-POP image ``(width, height)``; the pickles do not store it.

    Raises:
        CalibrationError: the file is missing, unreadable or invalid (the message says
            which file, camera and field, and how to fix it).
    """
    path = Path(path)
    if path.is_dir():
        return _load_pop3d(path, unit_scale, trial, image_size)
    if not path.exists():
        raise _err(str(path), None, None, "does not exist; check the calibration path")
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml", ".xml"):
        # Imported here: calibration_formats builds on this module.
        from muppet3d_ros.core.calibration_formats import foreign_format, load_foreign

        if foreign_format(path):
            return load_foreign(path, unit_scale)
        return _load_yaml(path, unit_scale)
    if suffix == ".toml":
        return _load_toml(path, unit_scale)
    raise _err(
        str(path), None, None, "unknown calibration format; use .yaml, .toml or a 3D-POP directory"
    )


def save_calibration(
    rig: Rig, path: str | Path, unit_scale: float = ANIPOSE_DEFAULT_UNIT_SCALE
) -> None:
    """Write ``rig`` as our YAML (metres) or an Anipose TOML, chosen by the suffix.

    ``unit_scale`` (metres per unit) applies to TOML only: translations are written in
    that unit (millimetres by default, as Anipose) and recorded in ``[metadata]``.
    Values are written with full precision, so loading gives the same rig back.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix in (".yaml", ".yml"):
        _save_yaml(rig, path)
    elif suffix == ".toml":
        _save_toml(rig, path, unit_scale)
    else:
        raise CalibrationError(f"{path}: cannot save as {suffix!r}; use .yaml or .toml")


def _get(obj: Any, key: str, default: Any = None) -> Any:
    if isinstance(obj, Mapping):
        return obj.get(key, default)
    return getattr(obj, key, default)


def _binned_roi(info: Any, source: str, name: str) -> tuple[Any, Any, Any]:
    """Image size and ``K`` of the images a camera_info describes: its ``roi``, then binned.

    CameraInfo keeps ``k``, ``width`` and ``height`` at full sensor resolution; the
    images are the ``roi`` (0 width/height: all of it) divided by ``binning_x/y``
    (0 or 1: none), as ROS's image_geometry reads them.
    """
    width, height, k = _get(info, "width"), _get(info, "height"), _get(info, "k")
    roi = _get(info, "roi")
    bx, by = (int(_get(info, f"binning_{a}", 0) or 1) for a in ("x", "y"))
    x0, y0 = (int(_get(roi, f"{a}_offset", 0) or 0) for a in ("x", "y"))
    roi_w, roi_h = (int(_get(roi, f, 0) or 0) for f in ("width", "height"))
    if (bx, by, x0, y0, roi_w, roi_h) == (1, 1, 0, 0, 0, 0):
        return width, height, k
    width, height = (
        _positive_int(width, source, name, "width"),
        _positive_int(height, source, name, "height"),
    )
    roi_w, roi_h = roi_w or width - x0, roi_h or height - y0
    if x0 + roi_w > width or y0 + roi_h > height:
        raise _err(
            source,
            name,
            "roi",
            f"x {x0}+{roi_w}, y {y0}+{roi_h} lies outside the {width}x{height} sensor; "
            "fix the driver's roi or the calibrated size",
        )
    K = _array(k, (3, 3), source, name, "k").copy()
    K[0] = [K[0, 0] / bx, K[0, 1] / bx, (K[0, 2] - x0) / bx]
    K[1] = [K[1, 0] / by, K[1, 1] / by, (K[1, 2] - y0) / by]
    return roi_w // bx, roi_h // by, K


def rig_from_camera_infos(
    infos: Mapping[str, Any] | Sequence[Any],
    extrinsics: Rig | Mapping[str, Mapping[str, Any]] | None = None,
    world_frame: str = "world",
) -> Rig:
    """Build a rig from CameraInfo-like intrinsics and separate extrinsics.

    Args:
        infos: per camera, an object or mapping with ``k`` (9, row-major), ``d``,
            ``width`` and ``height`` (``sensor_msgs/CameraInfo`` or
            ``muppet3d_ros/CameraCalibration``), and optionally ``binning_x/y`` and
            ``roi``, which the camera's size and ``K`` then follow. A mapping is keyed
            by camera name; a sequence takes names from each item's ``name``. ``header.frame_id`` or
            ``frame_id`` gives the optical frame when present.
        extrinsics: a :class:`Rig` (its cameras' ``R``, ``t`` by name) or a mapping
            name -> ``{"R" or "rvec", "t"}`` in metres; ``None`` takes ``r`` (9) and
            ``t`` from the items themselves (``CameraCalibration``).
        world_frame: the frame the extrinsics refer to.

    Raises:
        CalibrationError: a camera lacks extrinsics or has an invalid field.
    """
    if isinstance(infos, Mapping):
        items = list(infos.items())
    else:
        items = [(_get(info, "name"), info) for info in infos]
    cameras = []
    for name, info in items:
        source = f"camera info {name!r}"
        header = _get(info, "header")
        frame_id = _get(header, "frame_id", "") if header is not None else ""
        frame_id = frame_id or _get(info, "frame_id", "") or ""
        if isinstance(extrinsics, Rig):
            if name not in extrinsics.names:
                raise _err(source, name, "extrinsics", f"not in the rig {extrinsics.names}")
            ext: Mapping[str, Any] = {"R": extrinsics[name].R, "t": extrinsics[name].t}
        elif extrinsics is not None:
            if name not in extrinsics:
                raise _err(source, name, "extrinsics", f"missing; have {sorted(extrinsics)}")
            ext = extrinsics[name]
        else:
            ext = {"R": _get(info, "r"), "t": _get(info, "t")}
        width, height, K = _binned_roi(info, source, name)
        cameras.append(
            make_camera(
                source,
                name=name,
                width=width,
                height=height,
                K=K,
                dist=_get(info, "d", []),
                R=_get(ext, "R"),
                rvec=_get(ext, "rvec"),
                t=_get(ext, "t"),
                frame_id=frame_id,
            )
        )
    return _make_rig(cameras, world_frame, "camera infos")


# sensor_msgs/CameraInfo distortion models that are OpenCV's pinhole model.
PINHOLE_DISTORTION_MODELS = frozenset({"", "plumb_bob", "rational_polynomial"})


@dataclasses.dataclass
class PartialCalibration:
    """A calibration file that may give some cameras only their pose.

    Labs often calibrate each lens once (the driver then publishes its
    intrinsics on ``<cam>/camera_info``) and the rig's poses separately; a YAML
    camera entry without ``K`` is such a camera, and :meth:`complete` takes its
    intrinsics from a ``camera_info`` message.

    Attributes:
        cameras: the cameras the file calibrates completely.
        poses: camera name -> ``{"R", "t", "frame_id"}`` (metres) of cameras without intrinsics.
        world_frame: the frame the extrinsics refer to.
        source: the file, for messages.
        order: every camera name in the file's order.
    """

    cameras: list[Camera]
    poses: dict[str, dict[str, Any]]
    world_frame: str
    source: str
    order: list[str]
    world: WorldFrame = dataclasses.field(default_factory=WorldFrame)

    @property
    def names(self) -> list[str]:
        return list(self.order)

    def complete(self, infos: Mapping[str, Any]) -> Rig:
        """The rig, with each pose-only camera's intrinsics from ``infos[name]`` (CameraInfo).

        Raises:
            CalibrationError: a pose-only camera has no info, or an unusable one.
        """
        missing = sorted(set(self.poses) - set(infos))
        if missing:
            raise _err(self.source, missing[0], "K", f"no intrinsics yet for {missing}")
        for name in self.poses:
            model = _get(infos[name], "distortion_model", "") or ""
            if model not in PINHOLE_DISTORTION_MODELS:
                raise _err(
                    f"camera info {name!r}",
                    name,
                    "distortion_model",
                    f"is {model!r}; only {sorted(PINHOLE_DISTORTION_MODELS - {''})} "
                    "(OpenCV's pinhole model) are supported",
                )
        from_infos = (
            list(rig_from_camera_infos({n: infos[n] for n in self.poses}, self.poses))
            if self.poses
            else []
        )
        for cam in from_infos:
            # A frame id written in the file wins over the driver's.
            cam.frame_id = self.poses[cam.name]["frame_id"] or cam.frame_id
        by_name = {c.name: c for c in [*self.cameras, *from_infos]}
        return _make_rig(
            [by_name[n] for n in self.order], self.world_frame, self.source, self.world
        )


def load_partial_calibration(
    path: str | Path, unit_scale: float | None = None
) -> PartialCalibration:
    """Like :func:`load_calibration`, but YAML cameras without ``K`` are kept as poses only.

    Anipose and 3D-POP files always hold intrinsics, so they come back complete.
    """
    from muppet3d_ros.core.calibration_formats import foreign_format

    path = Path(path)
    if path.suffix.lower() in (".yaml", ".yml") and path.is_file() and not foreign_format(path):
        cameras, poses, world_frame, order, world = _read_yaml(path, unit_scale)
        if not order:
            raise _err(str(path), None, "cameras", "no cameras found; a rig needs at least one")
        dupes = sorted({n for n in order if order.count(n) > 1})
        if dupes:
            raise _err(str(path), dupes[0], "name", f"duplicate camera names {dupes}; rename them")
        if not isinstance(world_frame, str) or not world_frame:
            raise _err(str(path), None, "world_frame", f"is {world_frame!r}; expected a frame name")
        return PartialCalibration(cameras, poses, world_frame, str(path), order, world)
    rig = load_calibration(path, unit_scale)
    return PartialCalibration(list(rig), {}, rig.world_frame, str(path), rig.names, rig.world)
