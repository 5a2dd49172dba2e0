"""The 3D-MuPPET public code's identity matching and triangulation, step by step.

This is the ``paper`` identity mode of :class:`~muppet3d_ros.core.fusion.Fusion`.
It reproduces what the repository alexhang212/3D-MuPPET runs, read function by
function (written anew; no upstream code is used):

``Utils/EvalUtils.py: MatchingAlgorithm`` (copied in ``Tracking/TrackingInference.py``)
    :func:`match_views`. For every pair of cameras with the same number of
    detections, every detection pair is triangulated (plain linear
    triangulation of the distorted pixels through ``K [R | t]``,
    ``BundleAdjustmentTool_Triangulation.TriangulatePoints``) and scored by the
    mean reprojection error of all its keypoints; a Hungarian assignment per
    camera pair keeps one candidate per detection. Candidates are compared on
    ONE keypoint (``Points3DArr[keel_index]``, see below) and merged greedily by
    ascending distance after Huang et al. 2020 while the distance is below
    ``DminThresh`` (200 mm): the test runs after the pair is taken, so the first
    pair at or beyond the threshold is merged too. A cluster is born from two
    candidates, which for one animal means three (or four) views.

``Evaluation/Eval_KPRCNN.py: Inference3DPOP`` and ``Tracking/TrackingInference.py: RunInference``
    :class:`PaperMatcher`. The top ``N`` detections by score of each camera
    (``N``: the known number of animals); in the first frame the clusters'
    indices become the global indices, bound to each member's SORT track; while
    fewer than ``cameras x N`` bindings exist, every later frame is matched
    again and a camera's unbound track joins global index ``g`` when its
    cluster holds the reference camera's detection of ``g``'s track (the
    reference camera is ``CamNames[1]`` in Eval_KPRCNN, ``CamNames[0]`` in
    TrackingInference). Once all are bound, nothing is matched again.

``Utils/BundleAdjustmentTool.py: BundleAdjustmentTool_Triangulation_Filter``
    :func:`triangulate_paper`. Each point seen by at least two views starts
    from the linear triangulation of its first two views (camera order); all
    points are refined by least squares on the distorted reprojection
    (``run``); observations whose reprojection error exceeds mean + 2 SD of all
    the frame's errors are dropped and the least squares re-run from the
    linear points (``OptimizeAndFilter``). Confidences are not used.

Which keypoint the matching compares: ``PrepareInputData`` orders a
candidate's points by name (``sorted``), so ``Points3DArr[i]`` is the ``i``-th
name in alphabetical order: ``bp_bottomKeel, bp_leftShoulder,
bp_rightShoulder, bp_tail, bp_topKeel, hd_beak, hd_leftEye, hd_nose,
hd_rightEye``. Eval_KPRCNN's ``KEEL_INDEX = 7`` is therefore the nose
(``hd_nose``; its names list is the KeypointRCNN output order, so the label is
the real nose), and TrackingInference's ``[3]`` ("bot keel instead of beak")
is the tail (``bp_tail``). :data:`MATCH_KEYPOINTS` names both.

Where this differs from upstream, and why:

- Tracks and detections are tied as upstream ties them (``link="box_sum"``,
  the default): a detection's track is the reported track whose box (SORT's
  filtered one, :attr:`~muppet3d_ros.core.detections.Detections.track_boxes`)
  has the coordinate sum nearest the detection's rounded sum, and a track's
  detection the one whose sum is nearest the track's rounded sum, so a track
  may take a neighbour's box, or two global indices one track. Where a
  tracker hands on no filtered boxes (our :class:`~muppet3d_ros.core.sort.Sort`
  behind the live tracker node), each detection's own box stands for its
  track's. ``link="track_id"`` is our deliberate alternative: the track ID on
  each detection, so a detection whose track SORT withholds is not bound.
- Where upstream raises, :class:`PaperMatcher` records a :class:`PaperFailure`
  (frame and reason) and binds nothing from then on, as upstream's run ends
  there: no camera pair with equal counts in the first frame, or in a later
  one while not every track is bound (``Eval_KPRCNN``; ``TrackingInference``
  skips such a frame); a reference camera without a binding for a missing
  global index, or whose bound track is not reported in the frame; a
  reference detection in no cluster; a camera with a clustered detection and
  no reported track.
- A cluster's entries are a Python ``set`` upstream, so which of two
  detections of one camera it reports depends on the string hash seed; here
  the first one added is reported.
- The Hungarian step uses ``scipy.optimize.linear_sum_assignment`` (the same
  optimum as upstream's own implementation; only the listing order of pairs
  differs, which matters only for exactly equal distances).
- Missing keypoints (NaN; upstream's detectors always give all nine) are
  left out of a candidate's error and of the triangulation.
- The least squares is a batched Gauss-Newton per point (minimum-norm steps,
  halved until the cost drops) rather than scipy's ``least_squares('trf')``
  over the whole frame: the points are independent, so the optimum is the
  same (``test_paper`` checks it against scipy).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linear_sum_assignment

from .camera import Rig
from .detections import Detections
from .keypoints import PIGEON, Skeleton
from .triangulation import TriangulationResult

#: The keypoint each upstream pipeline matches on, by its script.
MATCH_KEYPOINTS = {"Eval_KPRCNN": "hd_nose", "TrackingInference": "bp_tail"}
#: How :class:`PaperMatcher` ties SORT tracks to detections (module docstring).
PAPER_LINKS = ("box_sum", "track_id")
#: Upstream's world unit (3D-POP's calibrations are in millimetres), per metre.
UPSTREAM_MM_PER_M = 1000.0
#: Upstream's ``DminThresh``: 200 mm, in metres.
CLUSTER_DISTANCE_M = 0.2
#: Cost upstream never meets: a detection pair sharing no keypoint.
_NO_COST = 1e12
#: Gauss-Newton: most iterations, and the step (m) below which a point has converged.
_LSQ_ITERATIONS = 50
_LSQ_STEP_HALVINGS = 8
_LSQ_TOLERANCE_M = 1e-9
#: Central-difference step of the numerical Jacobian (m).
_JACOBIAN_STEP_M = 1e-6


def projection_matrices(rig: Rig) -> np.ndarray:
    """``(C, 3, 4)`` pixel projection matrices ``K [R | t]`` (``ComputeProjectionMatrix``),
    ``t`` in millimetres: :func:`linear_two_view` works in upstream's unit."""
    a = rig.arrays
    P = a.K @ a.extrinsics
    P[..., 3] *= UPSTREAM_MM_PER_M
    return P


def linear_two_view(P_a: np.ndarray, P_b: np.ndarray, uv_a: np.ndarray, uv_b: np.ndarray):
    """Linear triangulation of distorted pixels from two views, as ``cv2.triangulatePoints``.

    The four rows ``x P_3 - P_1``, ``y P_3 - P_2`` of both views, unnormalised,
    and the right singular vector of the smallest singular value; pixels are
    rounded to float32 first, as upstream hands them to OpenCV, and so is the
    homogeneous result, as OpenCV returns it in the points' type. The
    unnormalised solution depends on the world unit (for a pair of two
    animals' detections by tens of millimetres), so the matrices are in
    upstream's millimetres (:func:`projection_matrices`) and the points are
    returned in metres.

    Args:
        P_a, P_b: ``(..., 3, 4)`` projection matrices (broadcast against the points).
        uv_a, uv_b: ``(..., 2)`` pixels.

    Returns:
        ``(..., 3)`` points in metres; NaN where a pixel is NaN.
    """
    uv_a = np.asarray(uv_a, dtype=np.float32).astype(np.float64)
    uv_b = np.asarray(uv_b, dtype=np.float32).astype(np.float64)
    rows_a = uv_a[..., :, None] * P_a[..., 2:3, :] - P_a[..., :2, :]
    rows_b = uv_b[..., :, None] * P_b[..., 2:3, :] - P_b[..., :2, :]
    A = np.concatenate([rows_a, rows_b], axis=-2)
    ok = np.isfinite(A).all(axis=(-2, -1))
    out = np.full((*A.shape[:-2], 3), np.nan)
    if ok.any():
        X = np.linalg.svd(A[ok])[2][..., -1, :].astype(np.float32)
        w = X[..., 3:]
        # convertPointsFromHomogeneous divides by w, or by 1 where w is 0 (in float32).
        out[ok] = X[..., :3] / np.where(w == 0, np.float32(1.0), w) / UPSTREAM_MM_PER_M
    return out


def top_detections(det: Detections, num_animals: int) -> np.ndarray:
    """Indices of the ``num_animals`` best-scored detections, in their original order.

    Upstream sorts the indices by score (ascending, stable) and keeps the last
    ``N``: among equal scores the later detections win.
    """
    keep = np.argsort(det.scores, kind="stable")[len(det) - min(num_animals, len(det)) :]
    return np.sort(keep)


def _pair_candidates(rig: Rig, a: int, b: int, kp_a: np.ndarray, kp_b: np.ndarray, k: int):
    """One camera pair of :func:`match_views`: the Hungarian pairs and their point ``k``.

    Returns the row and column indices of the assignment and the ``(n, 3)``
    matching-keypoint points of the assigned pairs.
    """
    P = projection_matrices(rig)
    uv_a = kp_a[:, None, :, :2]  # (n, 1, K, 2)
    uv_b = kp_b[None, :, :, :2]  # (1, n, K, 2)
    uv_a, uv_b = np.broadcast_arrays(uv_a, uv_b)
    X = linear_two_view(P[a], P[b], uv_a, uv_b)  # (n, n, K, 3)
    cams = rig.subset([rig.names[a], rig.names[b]])
    err = cams.reprojection_errors(X, np.stack([uv_a, uv_b]))  # (2, n, n, K)
    valid = np.isfinite(X).all(axis=-1) & np.isfinite(err).all(axis=0)
    count = 2 * valid.sum(axis=-1)
    total = np.where(valid, err, 0.0).sum(axis=(0, -1))
    with np.errstate(invalid="ignore", divide="ignore"):
        cost = np.where(count > 0, total / count, _NO_COST)
    # Upstream's error matrix is float32.
    rows, cols = linear_sum_assignment(cost.astype(np.float32))
    return rows, cols, X[rows, cols, k]


def match_views(
    rig: Rig,
    keypoints: Mapping[str, np.ndarray],
    keypoint: str = MATCH_KEYPOINTS["TrackingInference"],
    max_distance_m: float = CLUSTER_DISTANCE_M,
    skeleton: Skeleton = PIGEON,
) -> list[dict[str, int]]:
    """Upstream's ``MatchingAlgorithm``: clusters of detections, one dict per cluster.

    Args:
        rig: the cameras; pairs are taken in its order (``itertools.combinations``).
        keypoints: camera name -> ``(n, K, 3)`` keypoints of its (top-N) detections.
        keypoint: the one keypoint candidates are compared on (:data:`MATCH_KEYPOINTS`).
        max_distance_m: ``DminThresh``.
        skeleton: the keypoint layout of ``keypoints``.

    Returns:
        Clusters in upstream's order (their index is upstream's global index):
        camera name -> detection index, for the cameras the cluster has.
    """
    k = skeleton.require(keypoint, "the paper's matching keypoint")
    names = rig.names
    entries: list[tuple[tuple[str, int], tuple[str, int]]] = []
    points = []
    for a in range(len(names)):
        for b in range(a + 1, len(names)):
            kp_a = keypoints.get(names[a])
            kp_b = keypoints.get(names[b])
            # Upstream skips a pair whose detection counts differ ("not same length").
            if kp_a is None or kp_b is None or len(kp_a) != len(kp_b) or not len(kp_a):
                continue
            rows, cols, X = _pair_candidates(rig, a, b, kp_a, kp_b, k)
            points.append(X)
            entries += [
                ((names[a], int(r)), (names[b], int(c))) for r, c in zip(rows, cols, strict=True)
            ]
    if not entries:
        return []
    pts = np.concatenate(points)
    d = np.linalg.norm(pts[:, None] - pts[None, :], axis=-1)
    # A candidate without the matching keypoint is never the closest (upstream has no NaN).
    d = np.where(np.isfinite(d), d, np.inf)
    np.fill_diagonal(d, np.inf)
    L = len(pts)
    # argmin on the matrix, entry by entry: ascending distance, ties by flat index.
    # (q, p) repeats (p, q) and changes nothing, so the upper triangle suffices.
    iu, ju = np.triu_indices(L, 1)
    du = d[iu, ju]
    order = np.lexsort((iu * L + ju, du))
    below = int(np.searchsorted(du[order], max_distance_m, side="left"))
    taken = list(order[: below + 1])
    pairs = [(int(iu[o]), int(ju[o])) for o in taken]
    if below == len(order) or not np.isfinite(du[order[below]]):
        # No finite distance at or beyond the threshold is left: the next argmin
        # of an all-inf matrix is entry (0, 0), candidate 0 with itself.
        pairs = [*pairs[:below], (0, 0)]
    clusters: list[list[tuple[str, int]]] = []
    for p, q in pairs:
        merged = list(dict.fromkeys(entries[p] + entries[q]))
        owners = {x for x, cl in enumerate(clusters) for e in cl if e in merged}
        if not owners:
            clusters.append(merged)
        elif len(owners) == 1:
            cl = clusters[owners.pop()]
            present = {cam for cam, _ in cl}
            cl += [e for e in merged if e[0] not in present and e not in cl]
    result = []
    for cl in clusters:
        first: dict[str, int] = {}
        for cam, j in cl:
            first.setdefault(cam, j)
        result.append({cam: first[cam] for cam in names if cam in first})
    return result


@dataclass(frozen=True)
class PaperFailure:
    """Where upstream's code would raise and stop: the frame (paper-mode step from 0) and why."""

    frame: int
    reason: str

    def __str__(self) -> str:
        return f"upstream's method fails on this sequence at frame {self.frame}: {self.reason}"


class _Links:
    """One frame's ties between each camera's reported SORT tracks and its top-N detections.

    Upstream's lists: the top-N detections in input order and their box
    coordinate sums; the reported tracks newest first (descending ID, see
    :mod:`~muppet3d_ros.core.paper_sort`) and the sums of their filtered boxes.
    Nearest sums are taken with upstream's ``list.index(min(...))``: the first
    of equal distances in those orders.
    """

    def __init__(self, views: Mapping[str, Detections], names: Sequence[str], n: int, link: str):
        self.link = link
        self.top: dict[str, np.ndarray] = {}
        self.det_tracks: dict[str, np.ndarray] = {}
        self.det_sums: dict[str, np.ndarray] = {}
        self.ids: dict[str, np.ndarray] = {}
        self.track_sums: dict[str, np.ndarray] = {}
        for name in names:
            det = views.get(name) or Detections.empty()
            top = top_detections(det, n)
            boxes, tracks = det.boxes[top], det.track_ids[top]
            filtered = det.track_boxes[top]
            # A tracker without filtered boxes: the detection's own box is its track's.
            filtered = np.where(np.isfinite(filtered).all(axis=1, keepdims=True), filtered, boxes)
            reported = np.flatnonzero(tracks >= 0)
            reported = reported[np.argsort(-tracks[reported], kind="stable")]
            self.top[name] = top
            self.det_tracks[name] = tracks
            self.det_sums[name] = boxes.sum(axis=1)
            self.ids[name] = tracks[reported]
            self.track_sums[name] = filtered[reported].sum(axis=1)

    def reported(self, camera: str) -> int:
        """How many tracks SORT reports (``len(TrackingOutList[x])``)."""
        return len(self.ids[camera])

    def track_of(self, camera: str, j: int) -> int | None:
        """The track of detection ``j``; upstream raises where the camera reports no track."""
        if not self.reported(camera):
            raise _UpstreamRaisesError(
                f"camera {camera} has a detection in a cluster but SORT reports no track"
            )
        if self.link == "track_id":
            t = int(self.det_tracks[camera][j])
            return t if t >= 0 else None
        gap = np.abs(self.track_sums[camera] - np.round(self.det_sums[camera][j]))
        return int(self.ids[camera][np.argmin(gap)])

    def track_sum(self, camera: str, track: int) -> float | None:
        """The box coordinate sum ``track`` is known by; None where it is not reported."""
        if self.link == "track_id":
            hit = np.flatnonzero(self.det_tracks[camera] == track)
            return float(self.det_sums[camera][hit[0]]) if hit.size else None
        hit = np.flatnonzero(self.ids[camera] == track)
        return float(self.track_sums[camera][hit[0]]) if hit.size else None

    def detection_of(self, camera: str, track: int) -> int | None:
        """The index into the camera's view of ``track``'s detection (None: upstream's
        "skipped a cam": the track is not reported, or the camera detected nothing)."""
        total = self.track_sum(camera, track)
        if total is None:
            return None
        if self.link == "track_id":
            j = int(np.flatnonzero(self.det_tracks[camera] == track)[0])
        else:
            j = int(np.argmin(np.abs(self.det_sums[camera] - np.round(total))))
        return int(self.top[camera][j])


class PaperMatcher:
    """Upstream's per-frame binding of global indices to SORT tracks (module docstring).

    State: per camera, global index -> track ID (``GlobalMatchedDict``),
    whether the first matching ran (``Rematched``) and whether all
    ``cameras x N`` bindings exist (``AllMatched``). Where upstream raises,
    :attr:`failure` is set and every later frame binds nothing, as upstream's
    run ends there. ``link`` (:data:`PAPER_LINKS`): how tracks and detections
    are tied, upstream's nearest box sums or our track IDs.
    """

    def __init__(
        self,
        num_animals: int,
        keypoint: str = MATCH_KEYPOINTS["TrackingInference"],
        max_distance_m: float = CLUSTER_DISTANCE_M,
        reference_camera: int = 0,
        skeleton: Skeleton = PIGEON,
        link: str = "box_sum",
    ):
        if num_animals < 1:
            raise ValueError(f"the paper's matching needs the number of animals, got {num_animals}")
        if link not in PAPER_LINKS:
            raise ValueError(
                f"paper_link {link!r} is unknown; choose one of {PAPER_LINKS} "
                "(box_sum: upstream's nearest box sums; track_id: the detections' track IDs)"
            )
        self.num_animals = num_animals
        self.keypoint = keypoint
        self.max_distance_m = max_distance_m
        self.reference_camera = reference_camera
        self.skeleton = skeleton
        self.link = link
        skeleton.require(keypoint, "the paper's matching keypoint")
        self.reset()

    def reset(self) -> None:
        """Forget every binding and any failure: the next frame is a first frame again."""
        self.bound: dict[str, dict[int, int]] = {}
        self.rematched = False
        self.all_matched = False
        self.frame = -1
        self.failure: PaperFailure | None = None

    def _count_bindings(self, names: Sequence[str]) -> None:
        total = sum(len(self.bound.get(n, {})) for n in names)
        self.all_matched = total == len(names) * self.num_animals

    def step(self, rig: Rig, views: Mapping[str, Detections]) -> dict[str, dict[int, int]]:
        """One frame: match if needed, then each camera's global index -> detection index.

        ``views``: camera name -> tracked detections (cameras not in the rig ignored).
        """
        names = rig.names
        self.frame += 1
        for n in names:
            self.bound.setdefault(n, {})
        if self.failure is None:
            links = _Links(views, names, self.num_animals, self.link)
            try:
                self._match(rig, views, links)
            except _UpstreamRaisesError as exc:
                self.failure = PaperFailure(self.frame, str(exc))
        if self.failure is not None:
            return {n: {} for n in names}
        out: dict[str, dict[int, int]] = {}
        for n in names:
            rows = {}
            for g, t in self.bound[n].items():
                j = links.detection_of(n, t)
                if j is not None:
                    rows[g] = j
            out[n] = rows
        return out

    def _match(self, rig: Rig, views: Mapping[str, Detections], links: _Links) -> None:
        """The matching blocks of one frame; raises where upstream raises."""
        names = rig.names
        clusters: list[dict[str, int]] | None = None

        def matched() -> list[dict[str, int]]:
            kp = {n: views[n].keypoints[links.top[n]] for n in names if n in views}
            return match_views(rig, kp, self.keypoint, self.max_distance_m, self.skeleton)

        if not self.rematched:
            clusters = matched()
            if not clusters:
                raise _UpstreamRaisesError(
                    "no two cameras have the same number of detections in its first frame, "
                    "so its matching finds nothing to bind"
                )
            for n in names:
                for g, cl in enumerate(clusters):
                    if n in cl:
                        t = links.track_of(n, cl[n])
                        if t is not None:
                            self.bound[n][g] = t
            self._count_bindings(names)
            self.rematched = True
        if not self.all_matched:
            clusters = matched() if clusters is None else clusters
            if not clusters:
                raise _UpstreamRaisesError(
                    "not every track is bound yet and no two cameras have the same number "
                    "of detections, so its re-matching finds no clusters"
                )
            self._rematch(rig, links, clusters)
            self._count_bindings(names)

    def _rematch(self, rig: Rig, links: _Links, clusters: list[dict[str, int]]) -> None:
        """The ``AllMatched == False`` block: bind unbound tracks through the reference camera."""
        names = rig.names
        if self.reference_camera >= len(names):
            raise _UpstreamRaisesError(
                f"the reference camera (index {self.reference_camera}) is not in the rig {names}"
            )
        ref = names[self.reference_camera]
        ref_sums = links.det_sums[ref]
        for n in names:
            bound = self.bound[n]
            tracked = links.reported(n)  # len(TrackingOutList[x])
            for k, cl in enumerate(clusters):
                if n not in cl:
                    continue
                t = links.track_of(n, cl[n])
                if t is None or t in bound.values():
                    continue
                hits = []
                for g in sorted(set(range(self.num_animals)) - set(bound)):
                    ref_track = self.bound[ref].get(g)
                    if ref_track is None:
                        raise _UpstreamRaisesError(
                            f"camera {n} has an unbound track in a cluster and the reference "
                            f"camera {ref} has no track bound to global index {g}"
                        )
                    ref_sum = links.track_sum(ref, ref_track)
                    if ref_sum is None:
                        raise _UpstreamRaisesError(
                            f"the reference camera {ref}'s track for global index {g} is not "
                            "in its SORT output in this frame"
                        )
                    # Upstream searches the reference camera's first len(TrackingOutList[x])
                    # detections (the count of this camera's tracks).
                    if tracked > len(ref_sums):
                        raise _UpstreamRaisesError(
                            f"camera {n} reports {tracked} tracks, the reference camera {ref} "
                            f"only {len(ref_sums)} detections"
                        )
                    local = int(np.argmin(np.abs(ref_sums[:tracked] - ref_sum)))
                    owner = next((x for x, c in enumerate(clusters) if c.get(ref) == local), None)
                    if owner is None:
                        raise _UpstreamRaisesError(
                            f"the reference camera {ref}'s detection of global index {g} is in "
                            "no cluster of this frame"
                        )
                    hits.append((g, owner))
                g = next((g for g, owner in hits if owner == k), None)
                if g is not None:
                    bound[g] = t


class _UpstreamRaisesError(Exception):
    """Where upstream's code raises (its message is the :class:`PaperFailure`'s reason)."""


def _gauss_newton(rig: Rig, start: np.ndarray, pixels: np.ndarray, obs: np.ndarray) -> np.ndarray:
    """Least squares of each point's distorted reprojection residuals over its observations.

    ``start (M, 3)``, ``pixels (C, M, 2)``, ``obs (C, M)``. Minimum-norm steps
    (a point seen once moves the least that fits its one view); a point
    without observations keeps its start.
    """
    X = start.copy()
    active = obs.any(axis=0) & np.isfinite(X).all(axis=1)
    if not active.any():
        return X
    Xa, px, ob = X[active], pixels[:, active], obs[:, active]
    target = np.where(ob[..., None], px, 0.0)

    def residuals(P: np.ndarray) -> np.ndarray:
        with np.errstate(invalid="ignore", over="ignore"):
            r = np.where(ob[..., None], rig.project(P) - target, 0.0)
        return r.transpose(1, 0, 2).reshape(len(P), -1)  # (M, 2C)

    def cost(r: np.ndarray) -> np.ndarray:
        c = np.einsum("mi,mi->m", r, r)
        return np.where(np.isfinite(c), c, np.inf)

    r = residuals(Xa)
    c = cost(r)
    eye = np.eye(3)
    for _ in range(_LSQ_ITERATIONS):
        h = _JACOBIAN_STEP_M
        J = np.stack(
            [(residuals(Xa + h * e) - residuals(Xa - h * e)) / (2 * h) for e in eye], axis=-1
        )  # (M, 2C, 3)
        ok = np.isfinite(J).all(axis=(1, 2)) & np.isfinite(r).all(axis=1)
        J = np.where(ok[:, None, None], J, 0.0)
        step = -(np.linalg.pinv(J) @ np.where(ok[:, None], r, 0.0)[..., None])[..., 0]
        scale = np.ones(len(Xa))
        moved = np.zeros(len(Xa), bool)
        for _ in range(_LSQ_STEP_HALVINGS):
            trial = Xa + scale[:, None] * step
            r_t = residuals(trial)
            c_t = cost(r_t)
            better = ~moved & (c_t < c)
            Xa = np.where(better[:, None], trial, Xa)
            r = np.where(better[:, None], r_t, r)
            c = np.where(better, c_t, c)
            moved |= better
            scale = np.where(moved, scale, scale / 2)
            if moved.all():
                break
        size = np.abs(scale[:, None] * step).max(axis=1)
        if not (moved & (size > _LSQ_TOLERANCE_M)).any():
            break
    X[active] = Xa
    return X


def triangulate_paper(rig: Rig, pixels: np.ndarray) -> TriangulationResult:
    """Upstream's ``BundleAdjustmentTool_Triangulation_Filter.run`` on one frame.

    Args:
        rig: the ``C`` cameras (their order is upstream's ``CamNames`` order).
        pixels: ``(C, N, K, 2)`` distorted pixels of every identity's keypoints; NaN = none.

    Returns:
        :class:`~muppet3d_ros.core.triangulation.TriangulationResult`. A point
        seen by fewer than two views is NaN (upstream leaves it out). After the
        rejection a point may keep one view or none (it then stays at its
        linear start); ``num_views``, ``reproj_error`` and ``used`` count the
        observations kept.
    """
    pixels = np.asarray(pixels, dtype=np.float64)
    C, N, K, _ = pixels.shape
    M = N * K
    px = pixels.reshape(C, M, 2)
    obs = np.isfinite(px).all(axis=-1)
    enough = obs.sum(axis=0) >= 2  # "Only 1 cam saw point": left out
    obs &= enough
    # PrepareInputData: the first two cameras that saw the point, in camera order.
    first = np.argsort(~obs, axis=0, kind="stable")[:2]
    P = projection_matrices(rig)
    idx = np.flatnonzero(enough)
    start = np.full((M, 3), np.nan)
    a, b = first[0, idx], first[1, idx]
    start[idx] = linear_two_view(P[a], P[b], px[a, idx], px[b, idx])
    # run: least squares from the linear points over every observation.
    points = _gauss_newton(rig, start, px, obs)
    with np.errstate(invalid="ignore", over="ignore"):
        err = rig.reprojection_errors(points, px)
    errors = err[obs]
    if errors.size:
        # OptimizeAndFilter: mean + 2 SD (numpy's std, ddof 0) over the whole frame.
        bound = errors.mean() + 2 * errors.std()
        outlier = obs & (err > bound)
        if outlier.any():
            obs &= ~outlier
            points = _gauss_newton(rig, start, px, obs)  # again from the linear points
            with np.errstate(invalid="ignore", over="ignore"):
                err = rig.reprojection_errors(points, px)
    points[~enough] = np.nan
    return TriangulationResult.from_views(points, obs, err, (N, K))
