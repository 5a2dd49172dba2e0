"""Reader for 3D-POP sequences: ground truth in our keypoint order and units.

Layout (one sequence directory; names as in the public data set)::

    <root>/Pop3DMetadata.csv                      Sequence, ViconTrial, SonyVideoName,
                                                  IndividualNum, Date, Subjects (";")
    <root>/Pigeon{NN}/Sequence{S}_n{NN}_{Date}/   one sequence:
        Videos/{Trial}-Cam{k}.mp4
        Annotation/{Trial}-Cam{k}-{BBox,Keypoint2D,Keypoint2DFiltered,Keypoint3D}.csv
        CalibrationInfo/{Trial}-Cam{k}-{Intrinsics,Extrinsics,SyncArray}.p
        TrainingSplit/{Train,Val,Test}/           the data set's 60/30/10 split, one folder
            {Trial}-Cam{k}.mp4                    each, videos and CSVs side by side
            {Trial}-Cam{k}-{BBox,Keypoint2D,Keypoint2DFiltered,Keypoint3D}.csv

A split folder is read like a sequence (upstream ``POP3D_Reader/Trial.py``
``GenerateFileNames(Type)`` and ``load3DPopTrainingSet``): its own videos and CSVs,
whose ``frame`` column counts its own video's frames from 0, and the calibration of
the sequence two levels up. Upstream reads a split's 2D ground truth from
``Keypoint2DFiltered`` (``Filter=True``) and a whole sequence's from ``Keypoint2D``
(``load3DPopDataset(Filter=False)``); so does :func:`load_sequence` unless told.

CSV columns: ``frame``, then ``{bird}_{kp}_{x,y}`` (2D, pixels, distorted
image), ``{bird}_{kp}_{x,y,z}`` (3D, millimetres, world frame) and
``{bird}_BBox_{x,y,w,h}``; empty or NaN where missing; the data set's files
also carry pandas' unnamed index column and marker columns (``{bird}_bp1_x`` ...),
which are ignored. The trial prefix is
taken from the files themselves, so either naming (sequence name or Vicon
trial) is read. The 3D file of the first camera is read; the 3D ground truth
is the same motion-capture data for every view (:meth:`Pop3DSequence.reprojection_error`
checks it against the 2D ground truth).

Everything returned is in canonical keypoint order, metres for 3D, pixels for
2D, boxes ``x1, y1, x2, y2``, NaN where missing; the calibration comes from
:func:`muppet3d_ros.core.calibration.load_calibration` (millimetres to metres).
"""

from __future__ import annotations

import csv
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from muppet3d_ros.core.calibration import POP3D_IMAGE_SIZE, load_calibration
from muppet3d_ros.core.camera import Rig
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES

MM_TO_M = 0.001
METADATA_FILE = "Pop3DMetadata.csv"
SPLIT_FOLDER = "TrainingSplit"
SPLITS = ("Train", "Val", "Test")
_BOX_FIELDS = ("x", "y", "w", "h")


class Pop3DError(ValueError):
    """A 3D-POP sequence is missing a file or a file is malformed (the message says which)."""


def read_metadata(root: str | Path) -> list[dict]:
    """Rows of ``Pop3DMetadata.csv`` under ``root`` (``Subjects`` split into a list)."""
    path = Path(root) / METADATA_FILE
    if not path.is_file():
        raise Pop3DError(f"{path} does not exist; give the 3D-POP root directory")
    with path.open(newline="") as fh:
        rows = list(csv.DictReader(fh))
    for i, row in enumerate(rows, start=2):
        missing = [c for c in ("Sequence", "IndividualNum", "Date", "Subjects") if not row.get(c)]
        if missing:
            raise Pop3DError(f"{path}:{i}: columns {missing} are empty or absent")
        row["Subjects"] = [s for s in row["Subjects"].split(";") if s]
    return rows


def sequence_dir(root: str | Path, sequence: int, split: str | None = None) -> Path:
    """Directory of sequence number ``sequence`` under the 3D-POP ``root``, or of its
    ``split`` (``'Train'``, ``'Val'``, ``'Test'``) when given."""
    if split is not None and split not in SPLITS:
        raise Pop3DError(f"split must be one of {SPLITS}, not {split!r}")
    for row in read_metadata(root):
        if int(row["Sequence"]) == sequence:
            n = int(row["IndividualNum"])
            path = Path(root) / f"Pigeon{n:02d}" / f"Sequence{sequence}_n{n:02d}_{row['Date']}"
            return path if split is None else path / SPLIT_FOLDER / split
    raise Pop3DError(f"sequence {sequence} is not in {Path(root) / METADATA_FILE}")


def split_of(path: str | Path) -> str | None:
    """``'Train'``, ``'Val'`` or ``'Test'`` when ``path`` is a split folder, else None."""
    path = Path(path)
    return path.name if path.parent.name == SPLIT_FOLDER and path.name in SPLITS else None


def is_pop3d(path: str | Path) -> bool:
    """Whether ``path`` looks like a 3D-POP sequence or split folder (by its layout)."""
    path = Path(path)
    folder = path if split_of(path) else path / "Annotation"
    return path.is_dir() and any(folder.glob("*-Cam*-Keypoint3D.csv"))


@dataclass
class Pop3DSequence:
    """Ground truth of one sequence.

    Attributes:
        path: sequence directory, or split folder.
        trial: file-name prefix of the sequence's files.
        subjects: bird IDs; slot ``n`` of every array is ``subjects[n]``.
        cameras: camera names (``cam1``...), the order of the camera axis.
        frames: ``(F,)`` frame numbers (the CSVs' ``frame`` column).
        keypoints3d: ``(F, N, K, 3)`` metres, world frame.
        keypoints2d: ``(C, F, N, K, 2)`` pixels.
        boxes: ``(C, F, N, 4)`` ``x1, y1, x2, y2`` pixels.
        rig: calibration (metres).
        num_individuals: ``IndividualNum`` from the metadata, else ``len(subjects)``.
        split: ``'Train'``, ``'Val'`` or ``'Test'`` for a split folder, else None.
    """

    path: Path
    trial: str
    subjects: list[str]
    cameras: list[str]
    frames: np.ndarray
    keypoints3d: np.ndarray
    keypoints2d: np.ndarray
    boxes: np.ndarray
    rig: Rig
    num_individuals: int
    split: str | None = None

    def video_path(self, camera: str) -> Path:
        """The video file of ``camera``."""
        if camera not in self.cameras:
            raise Pop3DError(f"unknown camera {camera!r}; the sequence has {self.cameras}")
        folder = self.path if self.split else self.path / "Videos"
        return folder / f"{self.trial}-Cam{_cam_number(camera)}.mp4"

    def iter_video(self, camera: str, start: int = 0) -> Iterator[tuple[int, np.ndarray]]:
        """Frames of ``camera``'s video as ``(index, BGR image)``, read lazily from ``start``."""
        path = self.video_path(camera)
        cap = cv2.VideoCapture(str(path))
        if not cap.isOpened():
            raise Pop3DError(f"cannot open video {path}; check that it exists and is readable")
        try:
            if start:
                cap.set(cv2.CAP_PROP_POS_FRAMES, start)
            index = start
            while True:
                ok, image = cap.read()
                if not ok:
                    return
                yield index, image
                index += 1
        finally:
            cap.release()

    def annotations(self, camera: int, row: int) -> tuple[np.ndarray, np.ndarray]:
        """Boxes ``(N, 4)`` and keypoints ``(N, K, 3)`` of the animals boxed in row ``row``
        of camera index ``camera``; the last keypoint column is COCO visibility (2 where
        annotated, 0 where not: 3D-POP does not mark occlusion)."""
        boxes = self.boxes[camera, row]
        keep = np.isfinite(boxes).all(axis=-1)
        xy = self.keypoints2d[camera, row, keep]
        seen = np.isfinite(xy).all(axis=-1, keepdims=True)
        return boxes[keep], np.concatenate([np.where(seen, xy, 0.0), 2.0 * seen], axis=-1)

    def iter_annotated(
        self, every: int = 1
    ) -> Iterator[tuple[str, int, np.ndarray, np.ndarray, np.ndarray]]:
        """``(camera, frame, BGR image, boxes, keypoints)`` of every ``every``-th annotated
        frame with at least one box, camera by camera (see :meth:`annotations`).

        Video frame ``i`` is annotation frame ``i``, as upstream pairs them
        (``Examples/SampleTrainingImages.py`` ``SaveImages``: ``df["frame"] == counter``).
        """
        for c, camera in enumerate(self.cameras):
            for index, image in self.iter_video(camera):
                row = int(np.searchsorted(self.frames, index))
                if row == len(self.frames) or self.frames[row] != index or row % every:
                    continue
                boxes, keypoints = self.annotations(c, row)
                if len(boxes):
                    yield camera, index, image, boxes, keypoints

    def reprojection_error(self) -> np.ndarray:
        """``(C,)`` median pixel distance between the projected 3D and the 2D ground truth.

        A few pixels at most on real data; large values mean the 3D file is not
        in the calibration's world frame or not in millimetres.
        """
        projected = self.rig.project(self.keypoints3d)  # (C, F, N, K, 2)
        d = np.linalg.norm(projected - self.keypoints2d, axis=-1).reshape(len(self.cameras), -1)
        return np.array(
            [np.median(r[np.isfinite(r)]) if np.isfinite(r).any() else np.nan for r in d]
        )


def _cam_number(camera: str) -> int:
    m = re.fullmatch(r"cam(\d+)", camera)
    if not m:
        raise Pop3DError(f"camera {camera!r} is not a 3D-POP camera name (cam1, cam2, ...)")
    return int(m.group(1))


def _read_csv(path: Path) -> tuple[list[str], np.ndarray]:
    if not path.is_file():
        raise Pop3DError(f"{path} does not exist; the sequence is incomplete")
    with path.open(newline="") as fh:
        reader = csv.reader(fh)
        try:
            header = next(reader)
        except StopIteration:
            raise Pop3DError(f"{path} is empty; expected a header row") from None
        rows = list(reader)
    if "frame" not in header:
        raise Pop3DError(f"{path}: no 'frame' column in the header")
    table = np.full((len(rows), len(header)), np.nan)
    for i, row in enumerate(rows):
        if len(row) > len(header):
            raise Pop3DError(f"{path}:{i + 2}: {len(row)} fields, header has {len(header)}")
        for j, v in enumerate(row):
            if v.strip():
                try:
                    table[i, j] = float(v)
                except ValueError:
                    raise Pop3DError(
                        f"{path}:{i + 2}: field {header[j]!r} = {v!r} is not a number"
                    ) from None
    return header, table


def _frames_of(path: Path, header: list[str], table: np.ndarray) -> np.ndarray:
    f = table[:, header.index("frame")]
    if not np.isfinite(f).all():
        raise Pop3DError(f"{path}: rows without a frame number")
    return f.astype(np.int64)


def _gather(
    path: Path,
    header: list[str],
    table: np.ndarray,
    frames: np.ndarray,
    subjects: list[str],
    parts: list[str],
    axes: tuple[str, ...],
) -> np.ndarray:
    """``(F, N, len(parts), len(axes))`` values by column name, rows placed by frame number."""
    col = {name: j for j, name in enumerate(header)}
    idx = np.full((len(subjects), len(parts), len(axes)), -1, dtype=np.intp)
    for n, bird in enumerate(subjects):
        for p, part in enumerate(parts):
            for a, axis in enumerate(axes):
                idx[n, p, a] = col.get(f"{bird}_{part}_{axis}", -1)
    padded = np.hstack([table, np.full((len(table), 1), np.nan)])  # column -1: all NaN
    values = padded[:, idx]  # (R, N, P, A)
    row_frames = _frames_of(path, header, table)
    out = np.full((len(frames), *idx.shape), np.nan)
    pos = np.searchsorted(frames, row_frames)
    ok = (pos < len(frames)) & (frames[np.minimum(pos, len(frames) - 1)] == row_frames)
    out[pos[ok]] = values[ok]
    return out


def _subjects_from_header(header: list[str]) -> list[str]:
    pattern = re.compile(rf"(.+)_({'|'.join(KEYPOINT_NAMES)})_x")
    seen: dict[str, None] = {}
    for name in header:
        m = pattern.fullmatch(name)
        if m:
            seen.setdefault(m.group(1))
    return list(seen)


def _metadata_row(path: Path) -> dict | None:
    root = path.parent.parent
    if not (root / METADATA_FILE).is_file():
        return None
    m = re.match(r"Sequence(\d+)_", path.name)
    if not m:
        return None
    return next((r for r in read_metadata(root) if int(r["Sequence"]) == int(m.group(1))), None)


def _video_size(path: Path) -> tuple[int, int] | None:
    """``(width, height)`` of a video file, or None when it cannot be opened."""
    cap = cv2.VideoCapture(str(path))
    try:
        if not cap.isOpened():
            return None
        size = int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT))
    finally:
        cap.release()
    return size if min(size) > 0 else None


def load_sequence(path: str | Path, filtered_2d: bool | None = None) -> Pop3DSequence:
    """Read one 3D-POP sequence directory, or one of its ``TrainingSplit`` folders.

    Args:
        path: the sequence directory or a ``TrainingSplit/{Train,Val,Test}`` folder
            (see the module docstring); to open by number, use
            ``load_sequence(sequence_dir(root, number[, split]))``.
        filtered_2d: read ``Keypoint2DFiltered`` instead of ``Keypoint2D``; by
            default as upstream: filtered for a split, unfiltered for a sequence.

    The cameras' image size is the first camera's video size (3840x2160 without one).

    Raises:
        Pop3DError: a file is missing or malformed.
        CalibrationError: the calibration pickles are invalid.
    """
    path = Path(path)
    split = split_of(path)
    sequence = path.parent.parent if split else path
    ann = path if split else path / "Annotation"
    if filtered_2d is None:
        filtered_2d = split is not None
    found = sorted(ann.glob("*-Cam*-Keypoint3D.csv"))
    trials = {re.fullmatch(r"(.+)-Cam\d+-Keypoint3D\.csv", f.name).group(1) for f in found}
    if len(trials) != 1:
        raise Pop3DError(
            f"{ann}: expected the Keypoint3D CSVs of exactly one trial, found {sorted(trials)}"
        )
    trial = trials.pop()
    videos = path if split else path / "Videos"
    clips = sorted(videos.glob(f"{trial}-Cam*.mp4"))
    size = _video_size(clips[0]) if clips else None
    rig = load_calibration(sequence, trial=trial, image_size=size or POP3D_IMAGE_SIZE)
    cameras = rig.names
    meta = _metadata_row(sequence)
    p3 = ann / f"{trial}-Cam{_cam_number(cameras[0])}-Keypoint3D.csv"
    h3, t3 = _read_csv(p3)
    subjects = list(meta["Subjects"]) if meta else _subjects_from_header(h3)
    if not subjects:
        raise Pop3DError(f"{ann}: no '{{bird}}_{{keypoint}}_x' columns; cannot tell the birds")
    frames = np.unique(_frames_of(p3, h3, t3))
    kp_names = list(KEYPOINT_NAMES)
    kp3 = _gather(p3, h3, t3, frames, subjects, kp_names, ("x", "y", "z")) * MM_TO_M
    kp2, boxes = [], []
    kind = "Keypoint2DFiltered" if filtered_2d else "Keypoint2D"
    for cam in cameras:
        k = _cam_number(cam)
        p2 = ann / f"{trial}-Cam{k}-{kind}.csv"
        h2, t2 = _read_csv(p2)
        kp2.append(_gather(p2, h2, t2, frames, subjects, kp_names, ("x", "y")))
        pb = ann / f"{trial}-Cam{k}-BBox.csv"
        hb, tb = _read_csv(pb)
        xywh = _gather(pb, hb, tb, frames, subjects, ["BBox"], _BOX_FIELDS)[:, :, 0]
        boxes.append(np.concatenate([xywh[..., :2], xywh[..., :2] + xywh[..., 2:]], axis=-1))
    return Pop3DSequence(
        path=path,
        trial=trial,
        subjects=subjects,
        cameras=cameras,
        frames=frames,
        keypoints3d=kp3,
        keypoints2d=np.stack(kp2),
        boxes=np.stack(boxes),
        rig=rig,
        num_individuals=int(meta["IndividualNum"]) if meta else len(subjects),
        split=split,
    )
