"""Calibration files a ROS lab already has: camera_info YAML and OpenCV FileStorage.

``camera_calibration_parsers`` YAML -- the per-camera file a driver's
``camera_info_url`` points to (written by ``cameracalibrator``)::

    image_width: 640
    image_height: 480
    camera_name: narrow_stereo
    camera_matrix: {rows: 3, cols: 3, data: [fx, 0, cx, 0, fy, cy, 0, 0, 1]}
    distortion_model: plumb_bob
    distortion_coefficients: {rows: 1, cols: 5, data: [k1, k2, p1, p2, k3]}
    rectification_matrix: {rows: 3, cols: 3, data: [...]}
    projection_matrix: {rows: 3, cols: 4, data: [...]}

  It holds one camera's intrinsics and no pose, so it completes a rig whose
  poses come from elsewhere: :func:`read_camera_info_yaml` gives the same
  CameraInfo-like mapping that ``rig_from_camera_infos`` and
  ``PartialCalibration.complete`` take from a ``camera_info`` topic, and a rig
  YAML camera entry may name the file instead of giving ``K``::

      cameras:
        - name: cam0
          intrinsics: cam0.yaml     # relative to the rig file
          R: [[...], [...], [...]]  # or rvec
          t: [tx, ty, tz]

OpenCV FileStorage (``%YAML:1.0`` with ``!!opencv-matrix`` nodes, or ``.xml``),
  read with ``cv2.FileStorage``; see :func:`load_opencv_storage` for the layouts
  and key names accepted.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import yaml

from muppet3d_ros.core.calibration import (
    PINHOLE_DISTORTION_MODELS,
    _err,
    _make_rig,
    _require,
    make_camera,
)
from muppet3d_ros.core.camera import Camera, Rig

#: The fields of a camera_calibration_parsers matrix and their (rows, cols).
_CAMERA_INFO_MATRICES = {
    "camera_matrix": (3, 3),
    "rectification_matrix": (3, 3),
    "projection_matrix": (3, 4),
}

# OpenCV FileStorage key names, in the order they are looked for.
_K_KEYS = ("K", "camera_matrix", "cameraMatrix", "M")
_D_KEYS = ("D", "dist", "distortion_coefficients", "distCoeffs")
_R_KEYS = ("R", "rvec")
_T_KEYS = ("T", "t", "tvec")


def foreign_format(path: Path) -> str | None:
    """``"opencv"`` (FileStorage), ``"camera_info"`` (camera_calibration_parsers) or None (ours)."""
    if path.suffix.lower() == ".xml":
        return "opencv"
    text = path.read_text(errors="replace")
    # OpenCV's header is not YAML ("%YAML:1.0"), nor are its "!!opencv-matrix" tags to safe_load.
    if text.lstrip().startswith("%YAML:") or "!!opencv-matrix" in text:
        return "opencv"
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError:
        return None  # our reader reports the syntax error
    if isinstance(doc, dict) and "camera_matrix" in doc and "cameras" not in doc:
        return "camera_info"
    return None


def load_foreign(path: Path, unit_scale: float | None) -> Rig:
    """The rig of a file :func:`foreign_format` recognises.

    Raises:
        CalibrationError: the file holds intrinsics only (camera_info YAML), or is invalid.
    """
    if foreign_format(path) == "opencv":
        return load_opencv_storage(path, unit_scale)
    info = read_camera_info_yaml(path)
    raise _err(
        str(path),
        info["name"] or None,
        "R/t",
        "is a camera_calibration_parsers file: one camera's intrinsics, no pose; name it in a "
        f"rig YAML camera entry ('intrinsics: {path.name}' with R or rvec, and t)",
    )


# --- camera_calibration_parsers YAML ----------------------------------------------------------


def _info_matrix(doc: dict[str, Any], field: str, shape: tuple[int, int], source: str, cam: str):
    node = _require(doc, field, source, cam)
    if not isinstance(node, dict) or "data" not in node:
        raise _err(source, cam, field, "must be a mapping with rows, cols and data")
    rows, cols = node.get("rows", shape[0]), node.get("cols", shape[1])
    data = node["data"]
    if not isinstance(data, list) or len(data) != rows * cols:
        raise _err(source, cam, field, f"data has {len(data)} entries; rows x cols = {rows * cols}")
    if shape[0] and (rows, cols) != shape:
        raise _err(source, cam, field, f"is {rows}x{cols}; expected {shape[0]}x{shape[1]}")
    try:
        return [float(v) for v in data]
    except (TypeError, ValueError):
        raise _err(source, cam, field, f"data {data!r} is not numeric") from None


def read_camera_info_yaml(path: str | Path) -> dict[str, Any]:
    """One camera's intrinsics from a camera_calibration_parsers YAML, as CameraInfo fields.

    Returns:
        ``name``, ``width``, ``height``, ``distortion_model``, ``k`` (9, row-major), ``d``,
        ``r`` (9) and ``p`` (12) where the file has them: what ``rig_from_camera_infos``
        and ``PartialCalibration.complete`` read.

    Raises:
        CalibrationError: naming the file, the camera and the field at fault.
    """
    source = str(path)
    try:
        doc = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise _err(
            source, None, None, f"cannot be read ({exc}); check the intrinsics path"
        ) from None
    except yaml.YAMLError as exc:
        raise _err(source, None, None, f"is not valid YAML: {exc}") from None
    if not isinstance(doc, dict):
        raise _err(source, None, None, "must be a camera_calibration_parsers mapping")
    cam = str(doc.get("camera_name", "")) or Path(path).stem
    model = doc.get("distortion_model", "plumb_bob")
    if model not in PINHOLE_DISTORTION_MODELS:
        raise _err(
            source,
            cam,
            "distortion_model",
            f"is {model!r}; only {sorted(PINHOLE_DISTORTION_MODELS - {''})} "
            "(OpenCV's pinhole model) are supported",
        )
    info: dict[str, Any] = {
        "name": str(doc.get("camera_name", "")),
        "width": _require(doc, "image_width", source, cam),
        "height": _require(doc, "image_height", source, cam),
        "distortion_model": model,
        "k": _info_matrix(doc, "camera_matrix", (3, 3), source, cam),
        "d": _info_matrix(doc, "distortion_coefficients", (0, 0), source, cam)
        if "distortion_coefficients" in doc
        else [],
    }
    for field, key in (("rectification_matrix", "r"), ("projection_matrix", "p")):
        if field in doc:
            info[key] = _info_matrix(doc, field, _CAMERA_INFO_MATRICES[field], source, cam)
    return info


def camera_from_intrinsics_file(rig_path: Path, entry: dict[str, Any], scale: float) -> Camera:
    """A rig YAML camera entry whose ``intrinsics`` names a camera_calibration_parsers file.

    The pose (``R`` or ``rvec``, ``t`` times ``scale``) and ``frame_id`` are the entry's.
    """
    source = str(rig_path)
    name = entry.get("name")
    if "K" in entry:
        raise _err(source, name, "intrinsics", "and 'K' both given; keep one of them")
    file = Path(entry["intrinsics"])
    if not file.is_absolute():
        file = rig_path.parent / file
    info = read_camera_info_yaml(file)
    cam = make_camera(
        f"{source} (intrinsics {file})",
        name=name,
        width=info["width"],
        height=info["height"],
        K=info["k"],
        dist=info["d"],
        R=entry.get("R"),
        rvec=entry.get("rvec"),
        t=_require(entry, "t", source, name),
        frame_id=entry.get("frame_id", ""),
    )
    cam.t = cam.t * scale
    return cam


# --- OpenCV FileStorage -----------------------------------------------------------------------


def _value(node: cv2.FileNode) -> Any:
    """A FileStorage node as a numpy array (matrix or sequence), number or string."""
    if node.isString():
        return node.string()
    if node.isSeq():
        return np.array([_value(node.at(i)) for i in range(node.size())], dtype=object)
    if node.isInt() or node.isReal():
        return node.real()
    if node.isMap() and node.getNode("dt").empty():
        return None  # a camera's own mapping, read field by field
    mat = node.mat()
    return None if mat is None else np.asarray(mat, dtype=np.float64)


def _find(fields: dict[str, Any], keys: tuple[str, ...], suffix: str = "") -> tuple[str, Any]:
    for key in keys:
        for name in (key + suffix, f"{key}_{suffix}" if suffix else key):
            if name in fields and fields[name] is not None:
                return name, fields[name]
    return "", None


def _image_size(fields: dict[str, Any], suffix: str, source: str, cam: str) -> tuple[Any, Any]:
    # The camera's own size, else one for all (stereoCalibrate takes a single imageSize).
    for s in dict.fromkeys((suffix, "")):
        _, w = _find(fields, ("image_width", "width"), s)
        _, h = _find(fields, ("image_height", "height"), s)
        _, size = _find(fields, ("image_size", "imageSize"), s)
        if (w is not None and h is not None) or size is not None:
            break
    if w is None or h is None:
        if size is None:
            raise _err(
                source,
                cam,
                "image_width/image_height",
                "are missing; add them (or image_size: [w, h]), the image size the camera "
                "was calibrated at",
            )
        w, h = np.asarray(size, dtype=np.float64).ravel()[:2]
    return w, h


def _camera(
    fields: dict[str, Any], suffix: str, name: str, source: str, R: Any, t: Any, scale: float
) -> Camera:
    _, K = _find(fields, _K_KEYS, suffix)
    if K is None:
        raise _err(source, name, "K", f"is missing; add one of {[k + suffix for k in _K_KEYS]}")
    _, dist = _find(fields, _D_KEYS, suffix)
    if R is None or t is None:
        _, R = _find(fields, _R_KEYS, suffix)
        _, t = _find(fields, _T_KEYS, suffix)
    if R is None or t is None:
        raise _err(
            source,
            name,
            "R/T",
            f"are missing; add R{suffix} (3x3 or Rodrigues) and T{suffix} (world to camera), "
            "or load the intrinsics alone with read_camera_info_yaml",
        )
    R = np.asarray(R, dtype=np.float64)
    w, h = _image_size(fields, suffix, source, name)
    cam = make_camera(
        source,
        name=name,
        width=w,
        height=h,
        K=K,
        dist=[] if dist is None else np.asarray(dist, dtype=np.float64).ravel(),
        R=R if R.size == 9 else None,
        rvec=R if R.size != 9 else None,
        t=t,
    )
    cam.t = cam.t * scale
    return cam


def load_opencv_storage(path: str | Path, unit_scale: float | None = None) -> Rig:
    """A rig from an OpenCV FileStorage file (YAML or XML), read by ``cv2.FileStorage``.

    Layouts, tried in this order:

    * one top-level mapping per camera (named by its key), each holding the fields below;
    * numbered cameras: the fields with a suffix ``1``, ``2``, ... or ``_0``, ``_1``, ...
      (``K1``, ``D1``, ``K2``, ``D2``: ``cv2.stereoCalibrate``'s names, ``M1``/``M2`` in
      OpenCV's stereo sample). With one unnumbered ``R``, ``T`` (the second camera
      relative to the first, as ``stereoCalibrate`` returns them) the first camera is the
      world; else each camera has its own ``R<n>``, ``T<n>``. Cameras are named ``cam<n>``;
    * one camera at the top level, named by ``camera_name`` or else the file's stem.

    Fields (first key found wins): intrinsics ``K``, ``camera_matrix``, ``cameraMatrix``,
    ``M``; distortion ``D``, ``dist``, ``distortion_coefficients``, ``distCoeffs``
    (optional); rotation ``R`` (3x3, or a Rodrigues vector), ``rvec``; translation ``T``,
    ``t``, ``tvec`` (world to camera, ``x_cam = R x_world + T``); image size
    ``image_width`` and ``image_height`` (or ``width``/``height``, or ``image_size``/
    ``imageSize`` = [w, h]). Translations are in the board's unit: ``unit_scale`` (metres
    per unit) defaults to 1.

    Raises:
        CalibrationError: naming the file, the camera and the field at fault.
    """
    source = str(path)
    fs = cv2.FileStorage(source, cv2.FILE_STORAGE_READ)
    if not fs.isOpened():
        raise _err(source, None, None, "cv2.FileStorage cannot open it; is it OpenCV YAML/XML?")
    try:
        root = fs.root()
        # FileNode is not iterable; keys() is its one listing.
        names = root.keys()
        fields = {k: _value(root.getNode(k)) for k in names}
        per_camera = {}
        for k in names:
            node = root.getNode(k)
            if node.isMap():
                inner = node.keys()
                per_camera[k] = {f: _value(node.getNode(f)) for f in inner}
    finally:
        fs.release()
    scale = 1.0 if unit_scale is None else float(unit_scale)
    cameras = [
        _camera(f, "", name, source, None, None, scale)
        for name, f in per_camera.items()
        if _find(f, _K_KEYS)[1] is not None
    ]
    if not cameras:
        numbers = sorted(
            {
                m.group(2)
                for k in fields
                if (m := re.fullmatch(rf"({'|'.join(_K_KEYS)})_?(\d+)", k))
            },
            key=int,
        )
        stereo = _find(fields, _R_KEYS)[1] is not None and len(numbers) == 2
        for i, n in enumerate(numbers):
            suffix = n if any(k + n in fields for k in _K_KEYS) else f"_{n}"
            R, t = None, None
            if stereo:
                R, t = np.eye(3), np.zeros(3)
                if i == 1:
                    R, t = _find(fields, _R_KEYS)[1], _find(fields, _T_KEYS)[1]
            cameras.append(_camera(fields, suffix, f"cam{n}", source, R, t, scale))
    if not cameras:
        if _find(fields, _K_KEYS)[1] is None:
            raise _err(
                source,
                None,
                "K",
                f"no camera found (top-level keys {sorted(fields)}); see load_opencv_storage "
                "for the key names accepted",
            )
        name = fields.get("camera_name")
        name = name if isinstance(name, str) and name else Path(path).stem
        cameras.append(_camera(fields, "", name, source, None, None, scale))
    return _make_rig(cameras, "world", source)
