"""Pinhole camera with OpenCV lens distortion, and a rig of such cameras.

Conventions: world frame in metres (REP-103, z up); camera optical frame z
forward, x right, y down; ``x_cam = R @ x_world + t``; pixels with the origin
at the top-left corner of the top-left pixel, as OpenCV.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np


@dataclass
class Camera:
    """One calibrated camera (OpenCV model).

    Attributes:
        name: camera name (e.g. ``cam0``), also used for topic namespaces.
        width, height: image size in pixels.
        K: ``(3, 3)`` camera matrix.
        dist: OpenCV distortion ``(k1, k2, p1, p2[, k3[, k4, k5, k6]])``.
        R: ``(3, 3)`` world-to-camera rotation.
        t: ``(3,)`` world-to-camera translation in metres.
        frame_id: optical frame id; ``<name>_optical_frame`` by default.
    """

    name: str
    width: int
    height: int
    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    frame_id: str = ""

    def __post_init__(self) -> None:
        self.K = np.asarray(self.K, dtype=np.float64).reshape(3, 3)
        self.dist = np.asarray(self.dist, dtype=np.float64).ravel()
        if self.dist.size not in (0, 4, 5, 8):
            raise ValueError(
                f"camera {self.name!r}: distortion has {self.dist.size} coefficients; "
                "OpenCV's model takes 4, 5 or 8 (k1, k2, p1, p2[, k3[, k4, k5, k6]])"
            )
        self.dist = np.pad(self.dist, (0, 8 - self.dist.size))
        self.R = np.asarray(self.R, dtype=np.float64).reshape(3, 3)
        self.t = np.asarray(self.t, dtype=np.float64).reshape(3)
        self.width = int(self.width)
        self.height = int(self.height)
        if not self.frame_id:
            self.frame_id = f"{self.name}_optical_frame"

    @property
    def rvec(self) -> np.ndarray:
        """World-to-camera rotation as a Rodrigues vector."""
        return cv2.Rodrigues(self.R)[0].ravel()

    @property
    def center(self) -> np.ndarray:
        """Camera centre in world coordinates (metres)."""
        return -self.R.T @ self.t

    @property
    def extrinsic(self) -> np.ndarray:
        """``(3, 4)`` matrix ``[R | t]``: projection of undistorted normalised coordinates."""
        return np.hstack([self.R, self.t[:, None]])

    def to_camera(self, points: np.ndarray) -> np.ndarray:
        """World points ``(..., 3)`` to camera coordinates ``(..., 3)``."""
        return np.asarray(points, dtype=np.float64) @ self.R.T + self.t

    def distort_normalized(self, xy: np.ndarray) -> np.ndarray:
        """Apply the lens distortion to normalised coordinates ``(..., 2)``, giving pixels."""
        k1, k2, p1, p2, k3, k4, k5, k6 = self.dist
        x, y = xy[..., 0], xy[..., 1]
        r2 = x * x + y * y
        radial = (1 + r2 * (k1 + r2 * (k2 + r2 * k3))) / (1 + r2 * (k4 + r2 * (k5 + r2 * k6)))
        xd = x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x)
        yd = y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y
        fx, fy, cx, cy, skew = self.K[0, 0], self.K[1, 1], self.K[0, 2], self.K[1, 2], self.K[0, 1]
        return np.stack([fx * xd + skew * yd + cx, fy * yd + cy], axis=-1)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project world points ``(..., 3)`` to distorted pixels ``(..., 2)``.

        Points behind the camera (z <= 0) and non-finite points give NaN.
        Agrees with ``cv2.projectPoints`` where both are defined.
        """
        pc = self.to_camera(points)
        z = pc[..., 2]
        with np.errstate(divide="ignore", invalid="ignore"):
            xy = pc[..., :2] / z[..., None]
        uv = self.distort_normalized(xy)
        uv[~(z > 0)] = np.nan
        return uv

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(..., 2)`` to undistorted normalised coordinates ``(..., 2)``.

        NaN pixels stay NaN. Uses OpenCV's iterative inversion.
        """
        pixels = np.asarray(pixels, dtype=np.float64)
        flat = pixels.reshape(-1, 2)
        out = np.full_like(flat, np.nan)
        ok = np.isfinite(flat).all(axis=1)
        if ok.any():
            criteria = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-12)
            und = cv2.undistortPointsIter(
                flat[ok].reshape(-1, 1, 2), self.K, self.dist, None, None, criteria
            )
            out[ok] = und.reshape(-1, 2)
        return out.reshape(pixels.shape)

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        """Whether pixels ``(..., 2)`` lie inside the image (False for NaN)."""
        u, v = pixels[..., 0], pixels[..., 1]
        return (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)


@dataclass
class Rig:
    """The cameras of one recording set-up, sharing a world frame."""

    cameras: list[Camera]
    world_frame: str = "world"
    _index: dict[str, int] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        names = [c.name for c in self.cameras]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ValueError(f"rig has duplicate camera names {dupes}; give every camera its own")
        self._index = {n: i for i, n in enumerate(names)}

    def __len__(self) -> int:
        return len(self.cameras)

    def __iter__(self) -> Iterator[Camera]:
        return iter(self.cameras)

    def __getitem__(self, key: int | str) -> Camera:
        if isinstance(key, str):
            if key not in self._index:
                raise KeyError(f"unknown camera {key!r}; the rig has {self.names}")
            return self.cameras[self._index[key]]
        return self.cameras[key]

    @property
    def names(self) -> list[str]:
        return [c.name for c in self.cameras]

    def index(self, name: str) -> int:
        """Position of camera ``name`` in the rig."""
        return self._index[name]

    def subset(self, names: Sequence[str]) -> Rig:
        """A rig of the named cameras, in the given order."""
        return Rig([self[n] for n in names], self.world_frame)

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project world points ``(..., 3)`` into every camera: ``(C, ..., 2)``."""
        return np.stack([c.project(points) for c in self.cameras])

    @property
    def extrinsics(self) -> np.ndarray:
        """``(C, 3, 4)`` stack of ``[R | t]``."""
        return np.stack([c.extrinsic for c in self.cameras])
