"""A camera's images, from a video file (OpenCV) or from numbered image files.

Both give frames in order as :class:`Frame`: BGR pixels decoded from a video,
or a JPEG file's bytes as they are (no second lossy coding).
"""

from __future__ import annotations

import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np

from muppet3d_ros.io.errors import InputError

VIDEO_SUFFIXES = (".mp4", ".avi")


@dataclass
class Frame:
    """One image: ``index`` in the recording, and ``jpeg`` bytes or ``bgr`` pixels."""

    index: int
    jpeg: bytes | None = None
    bgr: np.ndarray | None = None


class VideoFrames:
    """The frames of one video file, decoded in order."""

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        cap = cv2.VideoCapture(str(self.path))
        if not cap.isOpened():
            raise InputError(f"{self.path}: OpenCV cannot open this video; is it a video file?")
        self.fps = float(cap.get(cv2.CAP_PROP_FPS))
        self.frame_count = int(cap.get(cv2.CAP_PROP_FRAME_COUNT))
        self.size = (
            int(cap.get(cv2.CAP_PROP_FRAME_WIDTH)),
            int(cap.get(cv2.CAP_PROP_FRAME_HEIGHT)),
        )
        cap.release()

    def frames(self, limit: int | None = None) -> Iterator[Frame]:
        cap = cv2.VideoCapture(str(self.path))
        try:
            index = 0
            while limit is None or index < limit:
                ok, image = cap.read()
                if not ok:
                    break
                yield Frame(index, bgr=image)
                index += 1
        finally:
            cap.release()


class ImageFiles:
    """Numbered image files of one camera: ``{index: path}``, read in index order."""

    def __init__(self, files: dict[int, Path]) -> None:
        if not files:
            raise InputError("no image files given")
        self.files = dict(sorted(files.items()))
        first = next(iter(self.files.values()))
        image = cv2.imread(str(first))
        if image is None:
            raise InputError(f"{first}: OpenCV cannot read this image")
        self.size = (image.shape[1], image.shape[0])
        self.frame_count = max(self.files) + 1
        self.fps = 0.0  # image files carry no rate

    @classmethod
    def matching(cls, folder: Path, pattern: str) -> ImageFiles:
        """The files of ``folder`` whose name matches ``pattern``, numbered by its group 1."""
        regex = re.compile(pattern)
        files = {
            int(m.group(1)): p
            for p in folder.iterdir()
            if (m := regex.fullmatch(p.name)) is not None
        }
        if not files:
            raise InputError(f"{folder}: no image named like {pattern!r}")
        return cls(files)

    def frames(self, limit: int | None = None) -> Iterator[Frame]:
        for index, path in self.files.items():
            if limit is not None and index >= limit:
                break
            if path.suffix.lower() in (".jpg", ".jpeg"):
                yield Frame(index, jpeg=path.read_bytes())
            else:
                image = cv2.imread(str(path))
                if image is None:
                    raise InputError(f"{path}: OpenCV cannot read this image")
                yield Frame(index, bgr=image)
