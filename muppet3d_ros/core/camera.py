"""Pinhole camera with OpenCV lens distortion, and a rig of such cameras.

Conventions: world frame in metres (its up axis and floor, where known, in
:class:`~muppet3d_ros.core.world.WorldFrame`); camera optical frame z forward,
x right, y down; ``x_cam = R @ x_world + t``; pixels with the origin
at the top-left corner of the top-left pixel, as OpenCV.
"""

from __future__ import annotations

import operator
from collections.abc import Iterator, Sequence
from dataclasses import dataclass, field

import cv2
import numpy as np

from .world import WorldFrame


def _distort(n: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """OpenCV lens model: normalised ``n (C, 2, P)`` (rows x, y) to distorted pixels ``(C, 2, P)``.

    ``K (C, 3, 3)`` and ``dist (C, 8)`` are the ``C`` cameras', slice ``c`` of
    ``n`` is seen by camera ``c``. On a few thousand points each numpy call
    costs more than its arithmetic, so x and y go through each term together
    and the rational and skew terms are skipped where they are zero.
    """
    k1, k2, _, _, k3 = dist.T[:5, :, None]
    sq = n * n
    r2 = sq[:, 0] + sq[:, 1]
    xy2 = 2 * n[:, 0] * n[:, 1]
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    if dist[:, 5:].any():
        k4, k5, k6 = dist.T[5:, :, None]
        radial /= 1 + r2 * (k4 + r2 * (k5 + r2 * k6))
    # Tangential: x gets p1 2xy + p2 (r2 + 2x^2), y gets p1 (r2 + 2y^2) + p2 2xy.
    p = dist[:, 2:4, None]
    d = n * radial[:, None] + p * xy2[:, None] + p[:, ::-1] * (r2[:, None] + 2 * sq)
    uv = K[:, :2, :2].diagonal(axis1=1, axis2=2)[:, :, None] * d + K[:, :2, 2:]
    if K[:, 0, 1].any():
        uv[:, 0] += K[:, 0, 1, None] * d[:, 1]
    return uv


def _project(
    R: np.ndarray, t: np.ndarray, K: np.ndarray, dist: np.ndarray, points: np.ndarray
) -> np.ndarray:
    """World points ``(P, 3)`` into ``C`` cameras: distorted pixels ``(C, P, 2)``, NaN behind.

    ``R (C, 3, 3)``, ``t (C, 3)``; one matrix product for all cameras, and the
    camera coordinates kept as ``(C, 3, P)`` rows, which the lens model reads unstrided
    (the result is a transposed view of its ``(C, 2, P)`` pixels).
    """
    pc = (R.reshape(-1, 3) @ points.T).reshape(len(R), 3, -1) + t[:, :, None]
    z = pc[:, 2:]
    with np.errstate(divide="ignore", invalid="ignore"):
        uv = _distort(pc[:, :2] / z, K, dist).transpose(0, 2, 1)
    uv[~(z[:, 0] > 0)] = np.nan
    return uv


# Stops once the redistorted point is within 1e-9 px of the pixel (a few iterations).
_UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 50, 1e-9)


def _undistort_points(pixels: np.ndarray, K: np.ndarray, dist: np.ndarray) -> np.ndarray:
    """Distorted pixels ``(C, ..., 2)`` to normalised coordinates (OpenCV, iterative).

    Slice ``c`` of ``pixels`` is seen by the camera of ``K[c]`` ``(C, 3, 3)`` and
    ``dist[c]`` ``(C, 8)``. Non-finite pixels give NaN. OpenCV is handed every
    point, non-finite ones included (masking them out first costs more than
    iterating on them), and its output for those is overwritten, for all
    cameras at once.
    """
    pixels = np.ascontiguousarray(pixels, dtype=np.float64)
    out = np.empty(pixels.shape)
    if not out.size:
        return out
    for c in range(len(pixels)):
        flat = pixels[c].reshape(-1, 1, 2)
        und = cv2.undistortPointsIter(flat, K[c], dist[c], None, None, _UNDISTORT_CRITERIA)
        out[c] = und.reshape(pixels.shape[1:])
    out[~(np.isfinite(pixels[..., 0]) & np.isfinite(pixels[..., 1]))] = np.nan
    return out


def closest_approach(
    ca: np.ndarray, da: np.ndarray, cb: np.ndarray, db: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Closest points of rays ``ca + s da`` and ``cb + t db`` (shapes ``(..., 3)``, broadcast).

    Returns ``p = ca + s da``, ``q = cb + t db`` ``(..., 3)`` and ``s``, ``t``
    ``(...)``; their midpoint is the two-ray triangulation. Parallel rays give
    NaN or inf; a negative ``s`` or ``t`` means the rays meet behind that origin.
    """
    w0 = ca - cb
    aa = np.einsum("...i,...i->...", da, da)
    ab = np.einsum("...i,...i->...", da, db)
    bb = np.einsum("...i,...i->...", db, db)
    dw = np.einsum("...i,...i->...", da, w0)
    ew = np.einsum("...i,...i->...", db, w0)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        denom = aa * bb - ab * ab
        s = (ab * ew - bb * dw) / denom
        t = (aa * ew - ab * dw) / denom
        return ca + s[..., None] * da, cb + t[..., None] * db, s, t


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

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project world points ``(..., 3)`` to distorted pixels ``(..., 2)``.

        Points behind the camera (z <= 0) and non-finite points give NaN.
        Agrees with ``cv2.projectPoints`` where both are defined.
        """
        pts = np.asarray(points, dtype=np.float64)
        uv = _project(self.R[None], self.t[None], self.K[None], self.dist[None], pts.reshape(-1, 3))
        return uv.reshape(*pts.shape[:-1], 2)

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(..., 2)`` to undistorted normalised coordinates ``(..., 2)``.

        NaN pixels stay NaN. Uses OpenCV's iterative inversion.
        """
        return _undistort_points(np.asarray(pixels)[None], self.K[None], self.dist[None])[0]

    def rays(self, pixels: np.ndarray) -> np.ndarray:
        """Unit world directions ``(..., 3)`` of the rays through distorted ``pixels (..., 2)``.

        The rays start at :attr:`center`; NaN pixels give NaN directions.
        """
        norm = self.undistort(pixels)
        d = np.concatenate([norm, np.ones((*norm.shape[:-1], 1))], axis=-1) @ self.R
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def in_image(self, pixels: np.ndarray) -> np.ndarray:
        """Whether pixels ``(..., 2)`` lie inside the image (False for NaN)."""
        u, v = pixels[..., 0], pixels[..., 1]
        return (u >= 0) & (u < self.width) & (v >= 0) & (v < self.height)


@dataclass(frozen=True)
class RigArrays:
    """The parameters of a rig's ``C`` cameras, stacked in rig order.

    Attributes:
        K: ``(C, 3, 3)`` camera matrices.
        dist: ``(C, 8)`` distortion coefficients.
        R: ``(C, 3, 3)`` world-to-camera rotations.
        t: ``(C, 3)`` world-to-camera translations (m).
        extrinsics: ``(C, 3, 4)`` ``[R | t]``.
        centers: ``(C, 3)`` camera centres in world coordinates (m).
    """

    K: np.ndarray
    dist: np.ndarray
    R: np.ndarray
    t: np.ndarray
    extrinsics: np.ndarray
    centers: np.ndarray


@dataclass
class Rig:
    """The cameras of one recording set-up, sharing a world frame.

    ``world`` is the frame's up axis and floor where the calibration declares
    them (:class:`~muppet3d_ros.core.world.WorldFrame`; unknown by default).
    """

    cameras: list[Camera]
    world_frame: str = "world"
    world: WorldFrame = field(default_factory=WorldFrame, compare=False)
    _index: dict[str, int] = field(init=False, repr=False)
    _arrays: tuple[list[object], RigArrays] | None = field(
        init=False, repr=False, compare=False, default=None
    )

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
        return Rig([self[n] for n in names], self.world_frame, self.world)

    @property
    def arrays(self) -> RigArrays:
        """The cameras' parameters stacked (:class:`RigArrays`) for all-camera numpy work.

        Rebuilt when a camera's ``K``, ``dist``, ``R`` or ``t`` is assigned anew
        (as ``cam.t = cam.t * scale`` does); arrays edited in place are not noticed.
        """
        # The sources themselves, not their ids: held here, they cannot be reused.
        sources = [a for c in self.cameras for a in (c, c.K, c.dist, c.R, c.t)]
        cached = self._arrays
        # map() over operator.is_ runs in C: this check runs several times a frame.
        if (
            cached is None
            or len(cached[0]) != len(sources)
            or not all(map(operator.is_, cached[0], sources))
        ):
            R = np.stack([c.R for c in self.cameras])
            t = np.stack([c.t for c in self.cameras])
            arrays = RigArrays(
                K=np.stack([c.K for c in self.cameras]),
                dist=np.stack([c.dist for c in self.cameras]),
                R=R,
                t=t,
                extrinsics=np.concatenate([R, t[:, :, None]], axis=2),
                centers=-np.einsum("cji,cj->ci", R, t),
            )
            for a in vars(arrays).values():
                a.flags.writeable = False
            self._arrays = (sources, arrays)
        return self._arrays[1]

    def project(self, points: np.ndarray) -> np.ndarray:
        """Project world points ``(..., 3)`` into every camera: ``(C, ..., 2)``.

        One numpy pass over all cameras; equals :meth:`Camera.project` per camera.
        """
        a = self.arrays
        pts = np.asarray(points, dtype=np.float64)
        uv = _project(a.R, a.t, a.K, a.dist, pts.reshape(-1, 3))
        return uv.reshape(len(self), *pts.shape[:-1], 2)

    def reprojection_errors(self, points: np.ndarray, pixels: np.ndarray) -> np.ndarray:
        """``(C, ...)`` pixel distances between projected ``points (..., 3)`` and ``pixels``.

        ``pixels`` broadcasts against the projections ``(C, ..., 2)``. Non-finite
        distances (NaN points or pixels, points behind a camera) are inf.
        """
        # Far-off points from degenerate input overflow in the lens model; they end up inf.
        with np.errstate(over="ignore", invalid="ignore"):
            d = self.project(points) - pixels
            # Written out over the two coordinates: numpy's reductions over a last axis
            # this short cost more than the arithmetic.
            err = np.sqrt(d[..., 0] * d[..., 0] + d[..., 1] * d[..., 1])
        return np.where(np.isfinite(err), err, np.inf)

    def undistort(self, pixels: np.ndarray) -> np.ndarray:
        """Distorted pixels ``(C, ..., 2)``, one slice per camera, to normalised coordinates.

        Equals :meth:`Camera.undistort` per camera.
        """
        pixels = np.asarray(pixels, dtype=np.float64)
        if pixels.ndim < 2 or pixels.shape[0] != len(self) or pixels.shape[-1] != 2:
            raise ValueError(f"pixels have shape {pixels.shape}; expected ({len(self)}, ..., 2)")
        a = self.arrays
        return _undistort_points(pixels, a.K, a.dist)

    @property
    def extrinsics(self) -> np.ndarray:
        """``(C, 3, 4)`` stack of ``[R | t]`` (read-only)."""
        return self.arrays.extrinsics
