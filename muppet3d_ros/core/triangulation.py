"""Multi-view triangulation, batched over points (animals x keypoints) and views.

:func:`triangulate_dlt` is the weighted linear (DLT) solver on undistorted
normalised coordinates. :func:`triangulate` is the pipeline's entry point: it
undistorts distorted pixels, weights each view by its keypoint confidence
(with a floor), keeps the views that agree with the best two-view hypothesis
or else rejects views whose reprojection error exceeds a gate (worst view
first, while enough views remain), and refines the points by Gauss-Newton on
the confidence-weighted reprojection error. Everything but the refinement is
numpy over whole arrays, with Python loops over cameras or rejection rounds only;
the refinement is a per-point kernel (:mod:`muppet3d_ros.core.jit`), whose few
dozen scalar operations per point cost less compiled than as array calls.

Missing data is NaN in, NaN out: a point seen by fewer than ``min_views``
usable views comes back as NaN, never as a guess.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np

from muppet3d_ros.core.camera import Rig, closest_approach
from muppet3d_ros.core.jit import kernel

#: Default reprojection gate in pixels (distorted image), for outlier views, for
#: 640-pixel-wide images (see :data:`DEFAULT_GATE_REFERENCE_WIDTH`). A view of a
#: hidden keypoint the pose model put 10-20 px off passes a 20 px gate and drags
#: the point: on held-out ten-bird images 10 px gave 3D MOTA 0.983 against
#: 0.874 at 20 px (12 px: 0.983, 15 px: 0.959), and changed the simulated
#: detector's result by less than 0.01.
DEFAULT_REPROJ_GATE_PX = 10.0
#: Image width at which a gate holds as given; each camera's gate is scaled by
#: its width over this, since keypoint errors in pixels grow with the resolution
#: (the same bird is six times as many pixels across in a 3840-wide image).
DEFAULT_GATE_REFERENCE_WIDTH = 640.0
#: Default lowest keypoint confidence a view needs to be used (any positive one).
DEFAULT_MIN_CONFIDENCE = 0.0
#: Default lowest weight of a used view. A pose model's confidence mostly says
#: whether a keypoint is hidden, not how well it is placed: on held-out
#: simulated ten-bird images the fast model puts keypoints it gives less than
#: 0.1 at 1.9 px median error (1 % beyond 10 px), and the bottom keel, hidden
#: in 87 % of the views, gets a median confidence of 0.01. Weighting by raw
#: confidence lets a single visible view decide such a keypoint; with the floor,
#: confidence still ranks the views without silencing the hidden ones.
DEFAULT_WEIGHT_FLOOR = 0.1
#: Default outlier bound relative to the frame's residual scale: after the fit, a
#: view of a point with more than ``min_views`` views is dropped (worst first,
#: the point refitted) while its reprojection error exceeds this many times the
#: median error of all views of the frame's points seen three or more times
#: (two-view residuals are equal in both views and say nothing of which is
#: wrong). The geometry decides, not the confidence: a fixed gate wide enough
#: for 4K noise lets a 50 px error through, and the paper's mean + 2 SD of the
#: frame moves with the outliers it should find, where the median does not.
DEFAULT_OUTLIER_SCALE = 5.0
#: Default lowest outlier bound, in pixels of a ``gate_reference_width``-wide
#: image, so that a frame of near-perfect views does not shed good ones for
#: noise of a pixel.
DEFAULT_MIN_GATE_PX = 1.5
#: Fewest residuals of three-view points a frame needs for its own scale; with
#: fewer only the fixed gate applies.
MIN_SCALE_SAMPLES = 12
#: Confidence bins (edges) over which a frame's residuals say how much each
#: confidence is worth (see :func:`_confidence_weights`).
CONFIDENCE_BIN_EDGES = np.array([0.25, 0.5, 0.75])
#: Most Gauss-Newton iterations of the final refinement.
REFINE_ITERATIONS = 3
#: The refinement of a point stops early once its step is below this (metres).
#: From a two-view start the steps shrink about a hundredfold each (7 mm, 70 um,
#: 0.5 um at most over the simulator's 1 px noise), so the step it skips is a
#: micrometre, far below any keypoint's accuracy.
REFINE_TOLERANCE_M = 1e-4


@dataclass
class TriangulationResult:
    """Triangulated keypoints of ``N`` animals x ``K`` keypoints from ``C`` cameras.

    Attributes:
        points: ``(N, K, 3)`` world coordinates in metres; NaN where not triangulated.
        num_views: ``(N, K)`` uint8, views used for each point (0 where NaN).
        reproj_error: ``(N, K)`` mean reprojection error in pixels over the used views.
        used: ``(C, N, K)`` bool, whether a view contributed to the point.
    """

    points: np.ndarray
    num_views: np.ndarray
    reproj_error: np.ndarray
    used: np.ndarray

    @classmethod
    def from_views(
        cls, points: np.ndarray, used: np.ndarray, err: np.ndarray, shape: tuple[int, int]
    ) -> TriangulationResult:
        """From flat points ``(P, 3)``, view use and pixel errors ``(C, P)``: ``(N, K)`` results.

        The reprojection error is the mean over the views used (NaN with none).
        """
        num_views = used.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            mean_err = np.where(used, err, 0.0).sum(axis=0) / num_views
        mean_err[num_views == 0] = np.nan
        return cls(
            points=points.reshape(*shape, 3),
            num_views=num_views.astype(np.uint8).reshape(shape),
            reproj_error=mean_err.reshape(shape),
            used=used.reshape(len(used), *shape),
        )


def check_dlt_inputs(
    P: np.ndarray, xy: np.ndarray, weights: np.ndarray | None
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """``P``, ``xy`` and the weights of a DLT as float arrays, checked; the weights default to 1."""
    P = np.asarray(P, dtype=np.float64)
    xy = np.asarray(xy, dtype=np.float64)
    if P.ndim != 3 or P.shape[1:] != (3, 4):
        raise ValueError(f"projection matrices have shape {P.shape}; expected (C, 3, 4)")
    if not np.isfinite(P).all():
        raise ValueError("projection matrices contain NaN or inf; check the calibration")
    if xy.ndim != 3 or xy.shape[0] != P.shape[0] or xy.shape[2] != 2:
        raise ValueError(f"coordinates have shape {xy.shape}; expected ({P.shape[0]}, N, 2)")
    if weights is None:
        w = np.ones(xy.shape[:2])
    else:
        w = np.asarray(weights, dtype=np.float64)
        if w.shape != xy.shape[:2]:
            raise ValueError(f"weights have shape {w.shape}; expected {xy.shape[:2]}")
    return P, xy, w


def triangulate_dlt(P: np.ndarray, xy: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Weighted linear triangulation of ``N`` points seen by ``C`` views.

    Each view adds the rows ``x P_3 - P_1`` and ``y P_3 - P_2`` (normalised to unit
    length for conditioning, then multiplied by the view's weight) to a ``(2C, 4)``
    system ``A`` per point; the point is the right singular vector of the smallest
    singular value, found as the eigenvector of the smallest eigenvalue of the
    ``(4, 4)`` normal matrix ``A^T A`` (one batched ``eigh``: about half the time of
    a batched SVD of ``A`` and, with unit rows, the same point to well below 1e-9 m;
    ``test_triangulation`` checks it against the per-point SVD).

    Args:
        P: ``(C, 3, 4)`` projection matrices of undistorted normalised coordinates
            (``[R | t]``, see :attr:`Rig.extrinsics`).
        xy: ``(C, N, 2)`` undistorted normalised coordinates; NaN = not seen.
        weights: ``(C, N)`` non-negative view weights; 0, NaN or inf = view not used.
            ``None`` weighs every view equally.

    Returns:
        ``(N, 3)`` points; NaN where fewer than two views are usable or the
        solution is at infinity.

    Raises:
        ValueError: shapes do not match, or ``P`` is not finite.
    """
    P, xy, w = check_dlt_inputs(P, xy, weights)
    n = xy.shape[1]
    # rows[c, i, j] = xy[c, i, j] * P[c, 2] - P[c, j]: shape (C, N, 2, 4).
    with np.errstate(invalid="ignore", over="ignore"):
        rows = xy[..., None] * P[:, None, None, 2, :] - P[:, None, :2, :]
        scale = np.abs(rows).max(axis=-1, keepdims=True)
        rows = rows / scale
        # np.linalg.norm's own formula for real vectors, without its dispatch.
        rows = rows / np.sqrt((rows * rows).sum(axis=-1, keepdims=True))
    ok = np.isfinite(rows).all(axis=(2, 3)) & np.isfinite(w) & (w > 0)
    w = np.where(ok, w, 0.0)
    # Only relative weights matter; dividing by the largest keeps huge weights finite.
    wmax = w.max(axis=0, initial=0.0)
    w = np.divide(w, wmax, out=np.zeros_like(w), where=wmax > 0)
    rows = np.where(ok[..., None, None], rows, 0.0) * w[..., None, None]
    A = rows.transpose(1, 0, 2, 3).reshape(n, 2 * P.shape[0], 4)
    out = np.full((n, 3), np.nan)
    solvable = ok.sum(axis=0) >= 2
    if solvable.any():
        As = A if solvable.all() else A[solvable]
        X = np.linalg.eigh(As.swapaxes(1, 2) @ As)[1][..., 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            pts = X[:, :3] / X[:, 3:]
        out[solvable] = np.where(np.isfinite(pts).all(axis=1, keepdims=True), pts, np.nan)
    return out


def _refine(
    rig: Rig, points: np.ndarray, xy: np.ndarray, w: np.ndarray, iterations: int
) -> np.ndarray:
    """Gauss-Newton on the weighted reprojection error in normalised coordinates.

    Residuals are scaled by each camera's mean focal length so that they are
    roughly pixels; a step is kept only where it lowers the point's cost, so
    the refinement never makes a point worse than its start. Each point stops
    after ``iterations`` steps, or earlier once its step is below
    :data:`REFINE_TOLERANCE_M` or no longer lowers its cost.
    """
    a = rig.arrays
    focal = (a.K[:, 0, 0] + a.K[:, 1, 1]) / 2
    sw = np.sqrt(w) * focal[:, None]  # (C, M) square-root weights, 0 = view not used
    return _gauss_newton(points, xy, sw, a.R, a.t, iterations, REFINE_TOLERANCE_M)


@kernel()
def _residual(
    R: np.ndarray,
    t: np.ndarray,
    xy: np.ndarray,
    s: float,
    c: int,
    m: int,
    x: float,
    y: float,
    z: float,
) -> tuple[float, float, float, float, float]:
    """Weighted residual of point ``(x, y, z)`` in view ``c`` of point ``m``: ``rx, ry``,
    the camera depth and the normalised projection ``u, v``."""
    pz = R[c, 2, 0] * x + R[c, 2, 1] * y + R[c, 2, 2] * z + t[c, 2]
    u = (R[c, 0, 0] * x + R[c, 0, 1] * y + R[c, 0, 2] * z + t[c, 0]) / pz
    v = (R[c, 1, 0] * x + R[c, 1, 1] * y + R[c, 1, 2] * z + t[c, 1]) / pz
    return (u - xy[c, m, 0]) * s, (v - xy[c, m, 1]) * s, pz, u, v


@kernel(
    "float64[:, ::1](Array(float64, 2, 'A', readonly=True), Array(float64, 3, 'A', readonly=True),"
    " Array(float64, 2, 'A', readonly=True), Array(float64, 3, 'A', readonly=True),"
    " Array(float64, 2, 'A', readonly=True), int64, float64)"
)
def _gauss_newton(
    points: np.ndarray,
    xy: np.ndarray,
    sw: np.ndarray,
    R: np.ndarray,
    t: np.ndarray,
    iterations: int,
    tolerance: float,
) -> np.ndarray:
    """Per point ``m``, Gauss-Newton from ``points[m]`` on
    ``sum_c |sw[c, m] (proj_c(X) - xy[c, m])|^2``.

    ``points (M, 3)``, ``xy (C, M, 2)`` normalised coordinates, ``sw (C, M)``
    (views with ``sw <= 0`` are not used), ``R (C, 3, 3)``, ``t (C, 3)``. The
    3x3 normal equations are damped by 1e-9 of their trace and solved by
    Cholesky; a non-finite cost or system ends the point's refinement.
    """
    C, M = sw.shape
    out = np.empty((M, 3))
    for m in range(M):
        x, y, z = points[m, 0], points[m, 1], points[m, 2]
        for _ in range(iterations):
            cost = 0.0
            h00 = h01 = h02 = h11 = h12 = h22 = 0.0
            g0 = g1 = g2 = 0.0
            for c in range(C):
                s = sw[c, m]
                if not s > 0:
                    continue
                rx, ry, pz, u, v = _residual(R, t, xy, s, c, m, x, y, z)
                cost += rx * rx + ry * ry
                # d(u, v)/dX = (R_0 - u R_2, R_1 - v R_2) / pz, weighted.
                k = s / pz
                a0 = (R[c, 0, 0] - u * R[c, 2, 0]) * k
                a1 = (R[c, 0, 1] - u * R[c, 2, 1]) * k
                a2 = (R[c, 0, 2] - u * R[c, 2, 2]) * k
                b0 = (R[c, 1, 0] - v * R[c, 2, 0]) * k
                b1 = (R[c, 1, 1] - v * R[c, 2, 1]) * k
                b2 = (R[c, 1, 2] - v * R[c, 2, 2]) * k
                h00 += a0 * a0 + b0 * b0
                h01 += a0 * a1 + b0 * b1
                h02 += a0 * a2 + b0 * b2
                h11 += a1 * a1 + b1 * b1
                h12 += a1 * a2 + b1 * b2
                h22 += a2 * a2 + b2 * b2
                g0 += a0 * rx + b0 * ry
                g1 += a1 * rx + b1 * ry
                g2 += a2 * rx + b2 * ry
            total = cost + h00 + h01 + h02 + h11 + h12 + h22 + g0 + g1 + g2
            if not np.isfinite(total):
                break
            damping = 1e-9 * (h00 + h11 + h22) + 1e-300
            # Cholesky of the damped H, then forward and back substitution for H d = -g.
            l00 = np.sqrt(h00 + damping)
            l10 = h01 / l00
            l20 = h02 / l00
            l11 = np.sqrt(h11 + damping - l10 * l10)
            l21 = (h12 - l20 * l10) / l11
            l22 = np.sqrt(h22 + damping - l20 * l20 - l21 * l21)
            y0 = -g0 / l00
            y1 = (-g1 - l10 * y0) / l11
            y2 = (-g2 - l20 * y0 - l21 * y1) / l22
            d2 = y2 / l22
            d1 = (y1 - l21 * d2) / l11
            d0 = (y0 - l10 * d1 - l20 * d2) / l00
            nx, ny, nz = x + d0, y + d1, z + d2
            new_cost = 0.0
            for c in range(C):
                s = sw[c, m]
                if s > 0:
                    rx, ry, _, _, _ = _residual(R, t, xy, s, c, m, nx, ny, nz)
                    new_cost += rx * rx + ry * ry
            if not new_cost < cost:
                break
            x, y, z = nx, ny, nz
            if max(abs(d0), abs(d1), abs(d2)) < tolerance:
                break
        out[m, 0], out[m, 1], out[m, 2] = x, y, z
    return out


@cache
def _view_pairs(num_cameras: int) -> tuple[np.ndarray, np.ndarray]:
    """Both views of every pair of ``num_cameras`` cameras, read-only.

    Built once per rig size: ``np.triu_indices`` costs more than the pairing it serves.
    """
    a, b = np.triu_indices(num_cameras, k=1)
    a.flags.writeable = False
    b.flags.writeable = False
    return a, b


@cache
def _out_of_pair(num_cameras: int) -> np.ndarray:
    """``(Pairs, C)`` read-only: whether a camera is outside each pair of :func:`_view_pairs`."""
    a, b = _view_pairs(num_cameras)
    mask = np.ones((len(a), num_cameras), bool)
    mask[np.arange(len(a)), a] = False
    mask[np.arange(len(a)), b] = False
    mask.flags.writeable = False
    return mask


@dataclass
class _Consensus:
    """What :func:`_consensus_views` found (``C`` views, ``M`` points).

    Attributes:
        used: ``(C, M)`` the inlier views of settled points, all views of the others.
        settled: ``(M,)`` a hypothesis gathered ``min_views`` inliers.
        points: ``(M, 3)`` the winning pair's point.
        bound: the inlier bound, in units of each view's gate (<= 1).
        residuals: ``(C, M)`` errors of the inlier views outside the winning pair
            against its point (out of sample, in gate units); NaN elsewhere.
    """

    used: np.ndarray
    settled: np.ndarray
    points: np.ndarray
    bound: float
    residuals: np.ndarray


def _winner(err: np.ndarray, used: np.ndarray, bound: float) -> np.ndarray:
    """Per point the pair whose point has the least truncated squared error over the
    used views (MSAC: a view beyond ``bound`` costs ``bound^2`` whatever its error).

    Counting inliers alone lets a pair with one wrong view win when its dragged
    point still lands within a loose bound of the other views; the truncated
    cost prefers the pair whose point the other views agree with closely.
    """
    clipped = np.minimum(err, bound)
    return np.where(used[None], clipped * clipped, 0.0).sum(axis=1).argmin(axis=0)


def _consensus_views(
    rig: Rig,
    xy: np.ndarray,
    px: np.ndarray,
    used: np.ndarray,
    min_views: int,
    gate: np.ndarray,
    outlier_scale: float,
    min_bound: float,
) -> _Consensus:
    """Views that agree with the best two-view hypothesis of each point.

    Every pair of cameras proposes each point it sees (the midpoint of the two
    rays, closed form, all pairs and points at once); the pair whose point
    reprojects within the gate (``(C,)`` px per view) in the most views wins,
    and its inlier views are kept. A single gross outlier can drag an all-view
    DLT far enough that an inlier view looks worst; a pair of inliers cannot be
    dragged. The fixed gate must pass every view a detector places within its
    noise at any resolution; the frame itself then says what its noise is: the
    winners' out-of-pair residuals (errors of views that took no part in the
    hypothesis, so no fit has absorbed them) give a median, and the vote is
    taken again with ``outlier_scale`` times it (at least ``min_bound``, at
    most the gate; see :data:`DEFAULT_OUTLIER_SCALE`). Points where no
    hypothesis gathers ``min_views`` inliers keep all their views and are not
    settled.
    """
    C, M = used.shape
    a, b = _view_pairs(C)
    arrays = rig.arrays
    with np.errstate(invalid="ignore", over="ignore"):
        # World directions R^T [x, y, 1] of every view's ray.
        rays = xy @ arrays.R[:, :2, :] + arrays.R[:, None, 2, :]
    centers = arrays.centers[:, None, :]
    p, q, _, _ = closest_approach(centers[a], rays[a], centers[b], rays[b])
    X = 0.5 * (p + q)  # (Pairs, M, 3) two-view hypotheses
    X[~(used[a] & used[b])] = np.nan
    # (Pairs, C, M) errors in units of each view's gate (inf where not finite).
    err = rig.reprojection_errors(X, px[:, None]).transpose(1, 0, 2) / gate[:, None]
    points = np.arange(M)
    out_of_pair = _out_of_pair(C)
    bound = 1.0
    best = _winner(err, used, bound)
    if outlier_scale > 0:
        eb = err[best, :, points].T  # (C, M) errors against each point's winner
        sample = eb[used & (eb <= bound) & out_of_pair[best].T]
        if sample.size >= MIN_SCALE_SAMPLES:
            median = np.partition(sample, sample.size // 2)[sample.size // 2]
            bound = min(max(outlier_scale * float(median), min_bound), 1.0)
            best = _winner(err, used, bound)
    eb = err[best, :, points].T
    chosen = used & (eb <= bound)
    settled = chosen.sum(axis=0) >= min_views
    residuals = np.where(chosen & out_of_pair[best].T & settled, eb, np.nan)
    return _Consensus(np.where(settled, chosen, used), settled, X[best, points], bound, residuals)


def _confidence_weights(
    conf: np.ndarray, residuals: np.ndarray, used: np.ndarray, prior: np.ndarray, floor: float
) -> np.ndarray:
    """View weights ``(C, M)`` from what the frame's residuals say each confidence is worth.

    The out-of-sample ``residuals`` (NaN where none) are binned by the view's
    confidence (:data:`CONFIDENCE_BIN_EDGES`); a bin's weight is the inverse
    variance ratio ``(s_min / s_bin)^2`` of its median residual ``s_bin`` to
    the best bin's, at least ``floor``. A detector whose low confidences mark
    hidden but well placed keypoints gets near-equal weights, one whose low
    confidences mark wrong points gets them down-weighted. A bin with too few
    residuals keeps the ``prior`` weights of its views.
    """
    bins = np.searchsorted(CONFIDENCE_BIN_EDGES, conf, side="right")  # np.digitize's bins
    known = np.isfinite(residuals)
    r, rb = residuals[known], bins[known]
    # One sort by bin, then residual, gives every bin's median at once.
    ordered = r[np.lexsort((r, rb))]
    counts = np.bincount(rb, minlength=len(CONFIDENCE_BIN_EDGES) + 1)
    starts = np.cumsum(counts) - counts
    enough = counts >= MIN_SCALE_SAMPLES
    if not enough.any():
        return prior
    scale = np.full(counts.size, np.nan)
    scale[enough] = ordered[starts[enough] + counts[enough] // 2]
    ratio = np.maximum((scale[enough].min() / scale) ** 2, floor)
    learned = ratio[bins]
    return np.where(used, np.where(np.isfinite(learned), learned, prior), 0.0)


def triangulate(
    rig: Rig,
    pixels: np.ndarray,
    confidence: np.ndarray,
    min_views: int = 2,
    reproj_gate_px: float = DEFAULT_REPROJ_GATE_PX,
    min_confidence: float = DEFAULT_MIN_CONFIDENCE,
    refine: bool = True,
    weight_floor: float = DEFAULT_WEIGHT_FLOOR,
    gate_reference_width: float = DEFAULT_GATE_REFERENCE_WIDTH,
    outlier_scale: float = DEFAULT_OUTLIER_SCALE,
    min_gate_px: float = DEFAULT_MIN_GATE_PX,
    learn_weights: bool = True,
) -> TriangulationResult:
    """Robust confidence-weighted triangulation of keypoints from distorted pixels.

    Steps: undistort each camera's pixels; drop views with non-finite pixels or
    a confidence that is not positive or below ``min_confidence``; weigh each
    view by its confidence, raised to at least ``weight_floor``; keep the views
    that agree (within the gate) with the best two-view hypothesis; for the
    points no hypothesis settled (and, without ``refine``, for all), a weighted
    DLT, and while such a point has more than ``min_views`` views and its worst
    view reprojects more than ``reproj_gate_px`` away, drop that view and solve
    again (vectorised over points, at most ``C - min_views`` rounds); finally
    (``refine``) a few Gauss-Newton steps on the weighted reprojection error,
    from the DLT point or, for a settled point, from its two-view hypothesis.

    Args:
        rig: the ``C`` cameras, in the order of the first axis of ``pixels``.
        pixels: ``(C, N, K, 2)`` distorted pixel coordinates; NaN = not seen.
        confidence: ``(C, N, K)`` keypoint confidences (weights of the views;
            0 or NaN = not seen).
        min_views: fewest views a point needs (>= 2); fewer gives NaN.
        reproj_gate_px: reprojection error above which a view is an outlier, in
            pixels of a ``gate_reference_width``-wide image.
        min_confidence: confidence below which a view is not used.
        refine: run the Gauss-Newton refinement.
        weight_floor: lowest weight of a used view, in [0, 1] (see
            :data:`DEFAULT_WEIGHT_FLOOR`); 0 weighs by the raw confidence.
        gate_reference_width: each camera's gate is ``reproj_gate_px`` times
            its image width over this; 0 uses ``reproj_gate_px`` as it is.

    Returns:
        :class:`TriangulationResult`; a point with a view it could not drop
        (only ``min_views`` left) keeps its large ``reproj_error`` for the caller
        to judge.

    Raises:
        ValueError: shapes do not match the rig, ``min_views < 2``, or
            ``weight_floor`` is outside [0, 1].
    """
    pixels = np.asarray(pixels, dtype=np.float64)
    confidence = np.asarray(confidence, dtype=np.float64)
    C = len(rig)
    if pixels.ndim != 4 or pixels.shape[0] != C or pixels.shape[3] != 2:
        raise ValueError(f"pixels have shape {pixels.shape}; expected ({C}, N, K, 2) for this rig")
    if confidence.shape != pixels.shape[:3]:
        raise ValueError(f"confidence has shape {confidence.shape}; expected {pixels.shape[:3]}")
    if min_views < 2:
        raise ValueError(f"min_views is {min_views}; a point needs at least 2 views")
    if not 0.0 <= weight_floor <= 1.0:
        raise ValueError(f"weight_floor is {weight_floor}; it must be in [0, 1]")
    if not (reproj_gate_px > 0 and gate_reference_width >= 0):
        raise ValueError(
            f"reproj_gate_px is {reproj_gate_px} and gate_reference_width "
            f"{gate_reference_width}; the gate must be > 0 and the width >= 0"
        )
    gate = np.full(C, float(reproj_gate_px))
    if gate_reference_width:
        gate *= np.array([cam.width for cam in rig.cameras]) / gate_reference_width
    _, N, K, _ = pixels.shape
    M = N * K
    px = pixels.reshape(C, M, 2)
    conf = confidence.reshape(C, M)
    xy = rig.undistort(px)
    with np.errstate(invalid="ignore"):
        used = np.isfinite(xy[..., 0]) & np.isfinite(xy[..., 1]) & np.isfinite(conf)
        used &= conf >= min_confidence
        used &= conf > 0
    # Only relative confidences matter; scaling by the largest keeps the weights finite.
    prior = np.where(used, np.maximum(conf, weight_floor), 0.0)
    wmax = prior.max(axis=0, initial=0.0)
    prior = np.divide(prior, wmax, out=np.zeros_like(prior), where=wmax > 0)
    w = prior
    P = rig.extrinsics
    enough = used.sum(axis=0) >= min_views
    used &= enough
    cons = _consensus_views(
        rig, xy, px, used, min_views, gate, outlier_scale, min_gate_px / reproj_gate_px
    )
    used, settled = cons.used, cons.settled
    if learn_weights:
        w = _confidence_weights(conf, cons.residuals, used, prior, weight_floor)
    points = np.full((M, 3), np.nan)
    w = np.where(used, w, 0.0)
    # The refinement takes a settled point from its two-view hypothesis to the same
    # weighted optimum over all its inliers that it reaches from the DLT, so with
    # refinement only the unsettled points need the DLT.
    dlt = enough & ~settled if refine else enough
    if refine:
        points[settled] = cons.points[settled]
    if dlt.any():
        points[dlt] = triangulate_dlt(P, xy[:, dlt], w[:, dlt])
    # Every view the consensus kept reprojects within the bound of a two-view point;
    # only the points it could not settle need the worst-view rejection.
    idx = np.flatnonzero(enough & ~settled)
    err = np.full((C, M), np.inf)
    if idx.size:
        err[:, idx] = rig.reprojection_errors(points[idx], px[:, idx])
    for _ in range(C - min_views):
        if not idx.size:
            break
        count = used[:, idx].sum(axis=0)
        # Worst relative to each view's gate.
        masked = np.where(used[:, idx], err[:, idx] / gate[:, None], -np.inf)
        worst = masked.argmax(axis=0)
        worst_err = masked.max(axis=0, initial=-np.inf)
        redo = (count > min_views) & (worst_err > cons.bound)
        if not redo.any():
            break
        idx = idx[redo]
        used[worst[redo], idx] = False
        w_redo = np.where(used[:, idx], w[:, idx], 0.0)
        points[idx] = triangulate_dlt(P, xy[:, idx], w_redo)
        err[:, idx] = rig.reprojection_errors(points[idx], px[:, idx])
    ok = np.isfinite(points).all(axis=1)
    if refine and ok.any():
        w_ok = np.where(used[:, ok], w[:, ok], 0.0)
        points[ok] = _refine(rig, points[ok], xy[:, ok], w_ok, REFINE_ITERATIONS)
    if ok.any():
        err[:, ok] = rig.reprojection_errors(points[ok], px[:, ok])
    solved = np.isfinite(points).all(axis=1)
    points[~solved] = np.nan
    used &= solved
    return TriangulationResult.from_views(points, used, err, (N, K))
