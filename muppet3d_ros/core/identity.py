"""Global identities across cameras: which per-camera track belongs to which animal.

Three modes (:attr:`IdentityConfig.mode`):

``cluster_once`` (formerly ``first_frame``, a name still accepted but deprecated)
    In the first frame set with tracked detections in at least two views, every
    pair of 2D poses from every pair of cameras is triangulated; the 3D
    candidates are clustered greedily by ascending distance while the distance
    is below ``cluster_max_distance_m``, at most one detection per camera per
    cluster (:func:`cluster_detections`, on all keypoints, with our ray-gap and
    confidence tests). Each cluster becomes a global identity bound to one track
    per camera. Later frame sets only follow the bound track IDs; a camera whose
    bound track is gone is skipped for that identity, for good. Nothing is
    re-matched. The paper's idea of binding once, with our clustering; not the
    paper's code (that is ``paper``).

``paper`` (3D-MuPPET's public code, step by step: :mod:`muppet3d_ros.core.paper`)
    Upstream's ``MatchingAlgorithm`` on one keypoint with the known number of
    animals (``num_animals``), re-matched every frame set until every camera
    has all of them bound, and its mean + 2 SD triangulation in the fusion.

``reassociate`` (default; after Chen et al. CVPR 2020 and the 4D association graph)
    Every frame set, each identity's predicted 3D pose is reprojected into every
    view and the view's detections are assigned to identities optimally
    (``scipy.optimize.linear_sum_assignment``) on the reprojection cost, gated.
    Bindings give hysteresis: a detection of the bound track is cheaper
    (``keep_bonus``); a bound track that disagrees with its identity for
    ``switch_frames`` frame sets in a row is unbound (an ID switch in that
    view) and its detections are bound where the assignment puts them; new or
    re-created tracks are bound to the identity they reproject onto. What no
    identity explains is clustered as in ``cluster_once``: a cluster seen by at
    least ``min_views_new`` cameras becomes a new identity (late entry), or is
    handed back to a nearby identity that lost its views (re-acquisition).
    Identities unseen for ``retire_after_s`` are retired; IDs are never reused.
    An identity whose triangulated views keep disagreeing (reprojection error
    above ``max_view_disagreement`` box sizes for ``dissolve_frames`` frame sets
    in a row: two animals' detections paired the wrong way round) is dissolved
    and its detections are clustered again.

A known group (``num_animals`` N given, in ``reassociate`` and ``cluster_once``)
has at most N identities, 1..N: once N exist no new one is founded. In
``reassociate`` an animal that comes back after an absence (its identity
retired) is given back the retired identity that fits it
(:func:`~muppet3d_ros.core.reidentify.reidentify`: where it left, how far it
could have walked since at ``reidentify_max_speed_m_s``, its bone lengths); where
two fit about as well, an ``AMBIGUOUS`` event names them. Where more than one
could be there the choice is provisional: once the animal's bones are learned
again (:meth:`IdentityManager.remember_bones`, at least half of them), every
provisional return is decided again jointly on them
(:func:`~muppet3d_ros.core.reidentify.settle`); an animal found to be another
retired identity takes it over, with its bindings (a ``RESTORED`` event naming
the identity and the one it replaces; the replaced one is retired again as it
was), and where an ambiguity was published a ``RESTORED`` event settles it
either way. A reset starts the group's IDs at 1 again.

In every mode an identity starts tentative and is confirmed by a frame set in
which three or more views agree on it (where the rig has three cameras), or by
``confirm_frames`` consecutive frame sets of agreeing views.

The reprojection cost of a detection against an identity is the mean pixel
distance over keypoints with confidence at least ``min_keypoint_confidence``,
divided by the detection box's size ``sqrt(w h)``. Pixel residuals grow as an
animal comes closer to a camera and with the image resolution; in units of the
animal's apparent size the gate means the same thing ("a fifth of a body")
near and far and on any camera. The table reports the cost in pixels.

Which detection feeds which identity's triangulation comes from the
assignment itself, every frame set; the table follows it with the hysteresis
above, so a switch costs no wrong triangulations, only a late table update.
"""

from __future__ import annotations

import math
import warnings
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from scipy.optimize import linear_sum_assignment

from .camera import Rig, closest_approach
from .detections import Detections, box_size
from .identity_events import IdentityEvent, IdentityEventKind
from .keypoints import PIGEON, Skeleton
from .paper import MATCH_KEYPOINTS, PaperFailure, PaperMatcher
from .reidentify import Departed, Reidentification, reidentify, settle
from .world import WorldFrame

MODES = ("reassociate", "cluster_once", "paper")
#: Old mode names, still accepted: old name -> current name.
DEPRECATED_MODES = {"first_frame": "cluster_once"}
_INFEASIBLE = 1e9


@dataclass
class IdentityConfig:
    """Parameters of :class:`IdentityManager` (SI units, costs in box sizes).

    Attributes:
        mode: ``reassociate`` (default), ``cluster_once`` or ``paper`` (see the
            module docstring); ``first_frame`` is read as ``cluster_once``.
        cluster_max_distance_m: two 3D candidates join a cluster only when their
            mean keypoint distance is strictly below this (the paper's 200 mm;
            in ``paper`` mode, the distance of the matching keypoint, upstream's
            ``DminThresh``).
        candidate_max_ray_gap_m: a pair of 2D poses is a 3D candidate only when
            the mean gap between its back-projected keypoint rays is at most
            this; pairs of different animals mostly miss each other by far more.
        min_keypoint_confidence: keypoints below this confidence are ignored by
            matching and clustering.
        min_shared_keypoints: fewest keypoints a cost or candidate may rest on.
        match_gate: largest reprojection cost (in box sizes) of an assignment.
        keep_bonus: cost subtracted for the detection of an identity's bound track.
        switch_frames: consecutive disagreeing frame sets before a bound track
            is declared switched and unbound.
        min_views_new: cameras that must agree before a new identity is made.
        new_identity_min_separation_m: a cluster closer than this (mean
            keypoint distance) to an identity's prediction is that identity.
        require_confirmed_tracks: only confirmed tracks may found an identity.
        retire_after_s: an identity unseen for this long is retired.
        num_animals: how many animals the recording holds; ``paper`` mode needs
            it (upstream's ``len(SequenceObj.Subjects)``); in the others it makes
            a known group (see the module docstring); 0: unknown.
        reidentify_max_speed_m_s: a known group's top speed: a retired identity
            can be an animal that reappears this far per second away (plus
            ``new_identity_min_separation_m``) from where it was last seen.
        reidentify_bone_margin: a known group's retired identity whose bone
            lengths differ from a reappearing animal's by less than this more
            (median relative difference) than the best one's fits as well: the
            choice is published as ambiguous.
        paper_match_keypoint: the one keypoint ``paper`` mode matches on:
            ``bp_tail`` as Tracking/TrackingInference.py, ``hd_nose`` as
            Evaluation/Eval_KPRCNN.py (:data:`~muppet3d_ros.core.paper.MATCH_KEYPOINTS`).
        paper_reference_camera: rig index of the camera ``paper`` mode re-matches
            through: 0 as TrackingInference.py, 1 as Eval_KPRCNN.py.
        paper_link: how ``paper`` mode ties SORT tracks to detections:
            ``box_sum`` (upstream's nearest box coordinate sums) or ``track_id``
            (:data:`~muppet3d_ros.core.paper.PAPER_LINKS`).
        min_height_m, max_height_m: a 3D candidate with a keypoint below or
            above these heights above the floor is not an animal: pairing
            two animals' detections across two views the wrong way round puts
            the "animal" off its true depth, often under the floor. Applied
            only where the world's up axis and floor are known
            (:mod:`~muppet3d_ros.core.world`).
        min_body_size_m, max_body_size_m: the largest distance between a 3D
            candidate's keypoints must lie within these (a wrong pairing shrinks
            or stretches the animal); NaN: the skeleton's size priors.
        max_view_disagreement: reprojection error, in box sizes, above which an
            identity's triangulated views disagree (two animals' detections
            paired the wrong way round).
        dissolve_frames: frame sets in a row of such disagreement after which the
            identity is dissolved and its detections clustered again.

    Lengths (``*_m``) are for a pigeon-sized animal; :class:`AnimalGates`
    multiplies them by the skeleton's :attr:`~muppet3d_ros.core.keypoints.Skeleton.scale`
    (all but ``max_height_m``, a property of the room).
    """

    mode: str = "reassociate"
    cluster_max_distance_m: float = 0.2
    candidate_max_ray_gap_m: float = 0.03
    min_keypoint_confidence: float = 0.2
    min_shared_keypoints: int = 3
    match_gate: float = 0.6
    keep_bonus: float = 0.15
    switch_frames: int = 5
    min_views_new: int = 2
    new_identity_min_separation_m: float = 0.15
    require_confirmed_tracks: bool = True
    retire_after_s: float = 3.0
    num_animals: int = 0
    reidentify_max_speed_m_s: float = 1.0
    reidentify_bone_margin: float = 0.03
    paper_match_keypoint: str = MATCH_KEYPOINTS["TrackingInference"]
    paper_reference_camera: int = 0
    paper_link: str = "box_sum"
    min_height_m: float = -0.03
    max_height_m: float = 3.0
    min_body_size_m: float = math.nan
    max_body_size_m: float = math.nan
    max_view_disagreement: float = 0.2
    dissolve_frames: int = 10

    def __post_init__(self) -> None:
        if self.mode in DEPRECATED_MODES:
            new = DEPRECATED_MODES[self.mode]
            warnings.warn(
                f"identity mode {self.mode!r} is now called {new!r}", DeprecationWarning, 2
            )
            self.mode = new
        if self.mode not in MODES:
            raise ValueError(f"identity mode {self.mode!r} is unknown; choose one of {MODES}")
        for name in (
            "cluster_max_distance_m",
            "candidate_max_ray_gap_m",
            "match_gate",
            "retire_after_s",
            "max_view_disagreement",
        ):
            if not getattr(self, name) > 0:
                raise ValueError(f"IdentityConfig.{name} must be > 0, got {getattr(self, name)}")
        for name in ("min_shared_keypoints", "switch_frames", "min_views_new", "dissolve_frames"):
            if getattr(self, name) < 1:
                raise ValueError(f"IdentityConfig.{name} must be >= 1, got {getattr(self, name)}")
        if self.min_views_new < 2:
            raise ValueError(
                "IdentityConfig.min_views_new must be >= 2: one view cannot place a 3D pose"
            )
        if self.mode == "paper" and self.num_animals < 1:
            raise ValueError(
                "identity mode 'paper' needs IdentityConfig.num_animals (the number of "
                "animals in the recording), as the paper's code does"
            )
        if self.num_animals < 0:
            raise ValueError(
                f"IdentityConfig.num_animals must be >= 0 (0: unknown), got {self.num_animals}"
            )
        if not self.reidentify_max_speed_m_s > 0 or not self.reidentify_bone_margin >= 0:
            raise ValueError(
                "IdentityConfig.reidentify_max_speed_m_s must be > 0 and "
                "reidentify_bone_margin >= 0"
            )
        if self.paper_reference_camera < 0:
            raise ValueError("IdentityConfig.paper_reference_camera must be >= 0")


@dataclass(frozen=True)
class AnimalGates:
    """:class:`IdentityConfig`'s distance gates for one kind of animal in one world."""

    cluster_max_distance_m: float
    candidate_max_ray_gap_m: float
    new_identity_min_separation_m: float
    reidentify_max_speed_m_s: float
    min_body_m: float
    max_body_m: float
    min_height_m: float
    max_height_m: float
    world: WorldFrame

    @classmethod
    def of(
        cls, config: IdentityConfig, skeleton: Skeleton = PIGEON, world: WorldFrame | None = None
    ) -> AnimalGates:
        """The config's lengths times the skeleton's scale; body sizes its own if not given."""
        s = skeleton.scale
        return cls(
            config.cluster_max_distance_m * s,
            config.candidate_max_ray_gap_m * s,
            config.new_identity_min_separation_m * s,
            config.reidentify_max_speed_m_s * s,
            skeleton.min_body_m if math.isnan(config.min_body_size_m) else config.min_body_size_m,
            skeleton.max_body_m if math.isnan(config.max_body_size_m) else config.max_body_size_m,
            config.min_height_m * s,
            config.max_height_m,
            world or WorldFrame(),
        )


@dataclass
class Cluster:
    """Detections of several cameras that show the same animal.

    Attributes:
        members: camera name -> detection index in that camera's view.
        pose: ``(K, 3)`` mean of the cluster's pairwise candidates (m), NaN where none.
    """

    members: dict[str, int]
    pose: np.ndarray


@dataclass
class Association:
    """Result of one :meth:`IdentityManager.associate`.

    Attributes:
        ids: ``(M,)`` active identities, ascending.
        det_index: ``(C, M)`` detection index in each rig camera's view feeding
            each identity, -1 for none.
        cost_px: ``(C, M)`` reprojection cost in pixels of those detections
            against the prediction, NaN where none or unpredicted.
        new_ids: identities created in this frame set (a known group's restored
            ones among them, and those a provisional return was found to be:
            they start afresh).
        retired_ids: identities retired in this frame set (and those a
            provisional return was found not to be).
        events: identity-table changes (:class:`~muppet3d_ros.core.identity_events.IdentityEvent`:
            their text, kind and identities).
    """

    ids: np.ndarray
    det_index: np.ndarray
    cost_px: np.ndarray
    new_ids: list[int] = field(default_factory=list)
    retired_ids: list[int] = field(default_factory=list)
    events: list[IdentityEvent] = field(default_factory=list)

    @property
    def changed(self) -> bool:
        """Whether the identity table changed."""
        return bool(self.events)


def _keypoint_rays(rig: Rig, name: str, keypoints: np.ndarray, min_conf: float):
    """Ray origin ``(3,)``, unit directions ``(N, K, 3)`` and validity ``(N, K)`` of a view.

    ``keypoints`` ``(N, K, 3)``: the view's keypoints (x, y, confidence).
    """
    cam = rig[name]
    d = cam.rays(keypoints[..., :2])
    valid = np.isfinite(d).all(axis=-1) & (keypoints[..., 2] >= min_conf)
    return cam.center, d, valid


def _pair_candidates(ray_a, ray_b, cfg: IdentityConfig, gates: AnimalGates):
    """Midpoint triangulation of every detection pair of two views.

    Returns the candidate points ``(Na, Nb, K, 3)`` (NaN where a keypoint is
    not in both views or the rays meet behind a camera) and the feasibility
    ``(Na, Nb)`` under the ray-gap and shared-keypoint limits.
    """
    ca, da, va = ray_a
    cb, db, vb = ray_b
    u = da[:, None]  # (Na, 1, K, 3)
    v = db[None, :]  # (1, Nb, K, 3)
    p, q, s, t = closest_approach(ca, u, cb, v)
    with np.errstate(invalid="ignore"):
        gap = np.linalg.norm(p - q, axis=-1)
        # Unit directions: 1 - (u.v)^2 is the squared sine of the rays' angle.
        parallel = 1.0 - np.einsum("...i,...i->...", u, v) ** 2 <= 1e-9
        ok = va[:, None] & vb[None, :] & (s > 0) & (t > 0) & ~parallel
    points = np.where(ok[..., None], 0.5 * (p + q), np.nan)
    count = ok.sum(axis=-1)
    mean_gap = np.where(ok, gap, 0.0).sum(axis=-1) / np.maximum(count, 1)
    feasible = (count >= cfg.min_shared_keypoints) & (mean_gap <= gates.candidate_max_ray_gap_m)
    return points, feasible & _plausible(points, feasible, gates)


def _plausible(points: np.ndarray, feasible: np.ndarray, gates: AnimalGates) -> np.ndarray:
    """Which candidates ``(..., K, 3)`` have an animal's height and size (:class:`AnimalGates`).

    Only the ``feasible`` ones are measured; the others come back False.
    """
    out = np.zeros(feasible.shape, bool)
    if not feasible.any():
        return out
    pts = points[feasible]  # (F, K, 3)
    with np.errstate(invalid="ignore"):
        size = np.nan_to_num(np.linalg.norm(pts[:, :, None] - pts[:, None], axis=-1), nan=0.0)
    size = size.max(axis=(1, 2))
    ok = (size >= gates.min_body_m) & (size <= gates.max_body_m)
    if gates.world.known:
        h = gates.world.heights(pts)
        with np.errstate(invalid="ignore"):
            low = np.nanmin(np.where(np.isfinite(h), h, np.inf), axis=-1)
            high = np.nanmax(np.where(np.isfinite(h), h, -np.inf), axis=-1)
        ok &= (low >= gates.min_height_m) & (high <= gates.max_height_m)
    out[feasible] = ok
    return out


def mean_pose_distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean distance over the keypoints both poses have: ``(P, K, 3) x (Q, K, 3) -> (P, Q)``.

    NaN where the two share no keypoint.
    """
    d = np.linalg.norm(a[:, None] - b[None, :], axis=-1)
    shared = np.isfinite(d)
    count = shared.sum(axis=-1)
    with np.errstate(invalid="ignore"):
        return np.where(count > 0, np.where(shared, d, 0.0).sum(axis=-1) / count, np.nan)


def cluster_detections(
    rig: Rig,
    views: Mapping[str, Detections],
    config: IdentityConfig,
    allowed: Mapping[str, np.ndarray] | None = None,
    gates: AnimalGates | None = None,
) -> list[Cluster]:
    """Group detections of several views into animals (Huang et al. 2020).

    Every pair of allowed detections of every pair of cameras is triangulated
    (all keypoints at once); candidates are merged greedily by ascending mean
    keypoint distance while it is below ``cluster_max_distance_m``, never
    putting two detections of one camera in one cluster. Clusters are then
    taken largest first (most cameras, then most supporting candidates), each
    detection used once; those left with at least ``min_views_new`` cameras
    are returned. The number of animals need not be known.

    Args:
        rig: the cameras.
        views: camera name -> detections (cameras missing from the rig are ignored).
        config: thresholds.
        allowed: camera name -> boolean mask of detections that may take part;
            all by default.
        gates: the distance gates; by default ``config``'s for a pigeon in an
            unknown world (no height gate).
    """
    gates = gates or AnimalGates.of(config)
    names = [n for n in rig.names if n in views and len(views[n])]
    if allowed is not None:
        names = [n for n in names if np.asarray(allowed[n], bool).any()]
    if len(names) < config.min_views_new:
        return []
    rays = {}
    index = {}
    for n in names:
        mask = np.ones(len(views[n]), bool) if allowed is None else np.asarray(allowed[n], bool)
        index[n] = np.nonzero(mask)[0]
        kp = views[n].keypoints[index[n]]
        rays[n] = _keypoint_rays(rig, n, kp, config.min_keypoint_confidence)
    cand_members: list[tuple[str, int, str, int]] = []
    cand_points = []
    for ia, a in enumerate(names):
        for b in names[ia + 1 :]:
            pts, feasible = _pair_candidates(rays[a], rays[b], config, gates)
            ii, jj = np.nonzero(feasible)
            cand_points.append(pts[ii, jj])
            cand_members += [
                (a, int(index[a][i]), b, int(index[b][j])) for i, j in zip(ii, jj, strict=True)
            ]
    if not cand_members:
        return []
    points = np.concatenate(cand_points)
    dist = mean_pose_distance(points, points)
    iu, ju = np.triu_indices(len(points), 1)
    dd = dist[iu, ju]
    close = np.nonzero(dd < gates.cluster_max_distance_m)[0]
    order = close[np.argsort(dd[close], kind="stable")]

    # Union of candidates; each root keeps its camera -> detection map.
    parent = list(range(len(points)))
    members = [{a: i, b: j} for a, i, b, j in cand_members]

    def root(x: int) -> int:
        while parent[x] != x:
            parent[x] = parent[parent[x]]
            x = parent[x]
        return x

    for k in order:
        ra, rb = root(int(iu[k])), root(int(ju[k]))
        if ra == rb:
            continue
        ma, mb = members[ra], members[rb]
        if any(ma[c] != mb[c] for c in ma.keys() & mb.keys()):
            continue
        parent[rb] = ra
        ma.update(mb)
    roots = np.array([root(x) for x in range(len(points))])
    groups = {}
    for cand, r in enumerate(roots):
        groups.setdefault(int(r), []).append(cand)
    ranked = sorted(groups.items(), key=lambda g: (-len(members[g[0]]), -len(g[1]), g[0]))

    used: set[tuple[str, int]] = set()
    clusters = []
    for r, cands in ranked:
        keep = {c: i for c, i in members[r].items() if (c, i) not in used}
        if len(keep) < config.min_views_new:
            continue
        support = [
            k
            for k in cands
            if keep.get(cand_members[k][0]) == cand_members[k][1]
            and keep.get(cand_members[k][2]) == cand_members[k][3]
        ]
        if not support:
            continue
        used.update(keep.items())
        sel = points[support]
        n = np.isfinite(sel).all(-1).sum(0)
        with np.errstate(invalid="ignore"):
            pose = np.where(n[:, None] > 0, np.nansum(sel, axis=0) / n[:, None], np.nan)
        clusters.append(Cluster(members=keep, pose=pose))
    return _join_complementary(clusters, gates, config.min_shared_keypoints)


def _join_complementary(
    clusters: list[Cluster], gates: AnimalGates, min_shared: int
) -> list[Cluster]:
    """Join clusters that are two sides of one animal, seen by two groups of cameras.

    A rig whose cameras each see one side (DeepFly3D's: three cameras a side of
    a tethered fly) gives one cluster per side: no camera pair across the
    sides shares the keypoints that would join them. Two clusters are such
    halves when no camera and fewer than ``min_shared`` keypoints are in both,
    their centres lie within half the largest animal size and the joined pose
    is no larger than that size. The closest halves are joined first.
    """
    while len(clusters) > 1:
        best: tuple[float, int, int] | None = None
        for i, a in enumerate(clusters):
            for j in range(i + 1, len(clusters)):
                b = clusters[j]
                if a.members.keys() & b.members.keys():
                    continue
                fa, fb = np.isfinite(a.pose).all(-1), np.isfinite(b.pose).all(-1)
                if (fa & fb).sum() >= min_shared or not fa.any() or not fb.any():
                    continue
                gap = float(np.linalg.norm(a.pose[fa].mean(0) - b.pose[fb].mean(0)))
                both = np.concatenate([a.pose[fa], b.pose[fb]])
                size = float(np.linalg.norm(both[:, None] - both[None], axis=-1).max())
                near = gap <= 0.5 * gates.max_body_m and size <= gates.max_body_m
                if near and (best is None or gap < best[0]):
                    best = (gap, i, j)
        if best is None:
            return clusters
        _, i, j = best
        a, b = clusters[i], clusters.pop(j)
        with np.errstate(invalid="ignore"):
            both_seen = np.isfinite(a.pose) & np.isfinite(b.pose)
            pose = np.where(np.isfinite(a.pose), a.pose, b.pose)
            pose = np.where(both_seen, 0.5 * (a.pose + b.pose), pose)
        clusters[i] = Cluster(members={**a.members, **b.members}, pose=pose)
    return clusters


def reprojection_costs(
    rig: Rig,
    name: str,
    predicted: np.ndarray,
    det: Detections,
    config: IdentityConfig,
) -> tuple[np.ndarray, np.ndarray]:
    """Cost of every detection of one view against every predicted 3D pose.

    Args:
        predicted: ``(M, K, 3)`` predicted poses (m), NaN allowed.
        det: the view's ``N`` detections.

    Returns:
        ``(M, N)`` mean pixel distance over keypoints with enough confidence
        and a finite reprojection, and the same divided by the box size
        ``sqrt(w h)``; both ``inf`` where fewer than ``min_shared_keypoints``
        keypoints are shared.
    """
    return _costs(rig[name].project(predicted), det.keypoints, det.boxes, config)


def _costs(
    uv: np.ndarray, kp: np.ndarray, boxes: np.ndarray, config: IdentityConfig
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`reprojection_costs` of projections ``uv (..., M, K, 2)`` against keypoints
    ``kp (..., N, K, 3)`` and boxes ``(..., N, 4)``, over any leading (view) axes."""
    du = uv[..., :, None, :, 0] - kp[..., None, :, :, 0]
    dv = uv[..., :, None, :, 1] - kp[..., None, :, :, 1]
    diff = np.sqrt(du * du + dv * dv)  # (..., M, N, K); cheaper than a norm over a 2-long axis
    valid = np.isfinite(diff) & (kp[..., None, :, :, 2] >= config.min_keypoint_confidence)
    count = valid.sum(axis=-1)
    px = np.where(valid, diff, 0.0).sum(axis=-1) / np.maximum(count, 1)
    px = np.where(count >= config.min_shared_keypoints, px, np.inf)
    return px, px / box_size(boxes)[..., None, :]


@dataclass
class _Identity:
    created_ns: int
    last_seen_ns: int
    confidence: float = 0.0
    costs: dict[str, float] = field(default_factory=dict)
    last_pose: np.ndarray | None = None
    confirmed: bool = False
    # Consecutive triangulated frame sets whose views agreed / disagreed.
    agreeing: int = 0
    disagreeing: int = 0


@dataclass
class _Provisional:
    """A known group's return given one of several retired identities that could be there.

    Attributes:
        before: the identity's record from before the return (it goes back to it
            where the animal turns out to be another).
        candidates: every identity that could be there, itself among them.
        published: whether the return was published as ambiguous.
        learned: the bone lengths learned since the return, NaN where not yet.
    """

    before: Departed
    candidates: tuple[int, ...]
    published: bool
    learned: np.ndarray


class IdentityManager:
    """The identity table and its per-frame-set update (see the module docstring).

    State: active identities, per camera the binding track -> identity (and
    its inverse), per bound track its run of disagreeing frame sets. Memory is
    bounded by the active identities and the cameras.
    """

    def __init__(
        self,
        rig: Rig,
        config: IdentityConfig | None = None,
        confidence_window: int = 30,
        confirm_frames: int = 3,
        skeleton: Skeleton = PIGEON,
        world: WorldFrame | None = None,
    ):
        self.rig = rig
        self.config = config or IdentityConfig()
        self.skeleton = skeleton
        #: The world frame the height gates measure in; the fusion updates it.
        self.world = world or WorldFrame()
        self._alpha = 1.0 / max(1, confidence_window)
        self.confirm_frames = confirm_frames
        self.reset()

    @property
    def known_group(self) -> bool:
        """Whether the number of animals is known and bounds the identities (not ``paper``)."""
        return self.config.num_animals > 0 and self.config.mode != "paper"

    def reset(self) -> None:
        """Forget every identity; IDs keep counting up (never reused in a run), except a
        known group's, which start at 1 again."""
        self._identities: dict[int, _Identity] = {}
        self._track_to_id: dict[str, dict[int, int]] = {n: {} for n in self.rig.names}
        self._id_to_track: dict[int, dict[str, int]] = {}
        self._disagree: dict[tuple[str, int], int] = {}
        self._bound_once = False
        # paper mode: upstream's global index -> our identity.
        self._paper_ids: dict[int, int] = {}
        self._paper = (
            PaperMatcher(
                self.config.num_animals,
                self.config.paper_match_keypoint,
                self.gates.cluster_max_distance_m,
                self.config.paper_reference_camera,
                self.skeleton,
                self.config.paper_link,
            )
            if self.config.mode == "paper"
            else None
        )
        # A known group's retired identities (restored when their animal is back)
        # and every identity's last learned bone lengths.
        self._departed: dict[int, Departed] = {}
        self._bones: dict[int, np.ndarray] = {}
        self._provisional: dict[int, _Provisional] = {}
        if not hasattr(self, "_next_id") or self.known_group:
            self._next_id = 1

    @property
    def gates(self) -> AnimalGates:
        """The distance gates of the current config, skeleton and world."""
        return AnimalGates.of(self.config, self.skeleton, self.world)

    @property
    def ids(self) -> np.ndarray:
        """Active identities, ascending."""
        return np.array(sorted(self._identities), dtype=np.int64)

    def table(self) -> dict[int, dict[str, object]]:
        """identity -> ``{"tracks": {camera: track}, "costs": {camera: px}, "confidence": c}``."""
        return {
            i: {
                "tracks": dict(sorted(self._id_to_track.get(i, {}).items())),
                "costs": dict(sorted(s.costs.items())),
                "confidence": s.confidence,
            }
            for i, s in sorted(self._identities.items())
        }

    # binding bookkeeping -------------------------------------------------

    def _bind(
        self, cam: str, track: int, ident: int, cost: float, events: list[IdentityEvent]
    ) -> None:
        old = self._id_to_track.setdefault(ident, {}).get(cam)
        if old is not None and old != track:
            self._unbind(cam, old, f"replaced by {cam}:{track}", events)
        self._track_to_id[cam][track] = ident
        self._id_to_track[ident][cam] = track
        self._identities[ident].costs[cam] = cost
        self._disagree.pop((cam, track), None)
        events.append(
            IdentityEvent(IdentityEventKind.BOUND, f"bound {cam}:{track} to id {ident}", (ident,))
        )

    def _unbind(self, cam: str, track: int, reason: str, events: list[IdentityEvent]) -> None:
        ident = self._track_to_id[cam].pop(track)
        self._id_to_track[ident].pop(cam, None)
        self._identities[ident].costs.pop(cam, None)
        self._disagree.pop((cam, track), None)
        events.append(
            IdentityEvent(
                IdentityEventKind.UNBOUND,
                f"unbound {cam}:{track} from id {ident} ({reason})",
                (ident,),
            )
        )

    def _new_identity(self, stamp_ns: int, reason: str, events: list[IdentityEvent]) -> int:
        ident = self._next_id
        self._next_id += 1
        self._identities[ident] = _Identity(created_ns=stamp_ns, last_seen_ns=stamp_ns)
        self._id_to_track[ident] = {}
        events.append(
            IdentityEvent(IdentityEventKind.CREATED, f"new id {ident} ({reason})", (ident,))
        )
        return ident

    def _found(
        self, stamp_ns: int, cluster: Cluster, reason: str, events: list[IdentityEvent]
    ) -> int | None:
        """The identity a cluster no active identity explains founds: a new one, or in a
        known group a retired one given back (None: the group is complete)."""
        if not self.known_group:
            return self._new_identity(stamp_ns, reason, events)
        if self._departed:
            found = self._reidentify(cluster.pose, stamp_ns, list(self._departed.values()))
            if found.ident is not None:
                # The animal may also be one another provisional return was given:
                # its candidates include those, for the joint decision.
                held = [p.before for p in self._provisional.values()]
                if held:
                    fits = self._reidentify(cluster.pose, stamp_ns, held).fits
                    found = replace(found, fits=(*found.fits, *fits))
                return self._restore(stamp_ns, found, events)
        if self._next_id <= self.config.num_animals:
            return self._new_identity(stamp_ns, reason, events)
        return None

    def _reidentify(
        self, pose: np.ndarray, stamp_ns: int, departed: list[Departed]
    ) -> Reidentification:
        return reidentify(
            pose,
            stamp_ns,
            departed,
            self.skeleton.bones,
            self.gates.reidentify_max_speed_m_s,
            self.gates.new_identity_min_separation_m,
            self.config.reidentify_bone_margin,
        )

    def _restore(self, stamp_ns: int, found: Reidentification, events: list[IdentityEvent]) -> int:
        ident = int(found.ident)
        before = self._departed.pop(ident)
        if len(found.fits) > 1:
            self._provisional[ident] = _Provisional(
                before, found.fits, bool(found.rivals), np.full(len(before.bones), np.nan)
            )
        self._identities[ident] = _Identity(created_ns=stamp_ns, last_seen_ns=stamp_ns)
        self._id_to_track[ident] = {}
        events.append(
            IdentityEvent(
                IdentityEventKind.RESTORED,
                f"restored id {ident} (back after {found.away_s:.1f} s, "
                f"{found.moved_m:.2f} m from where it was last seen)",
                (ident,),
            )
        )
        if found.rivals:
            others = ", ".join(str(i) for i in found.rivals)
            events.append(
                IdentityEvent(
                    IdentityEventKind.AMBIGUOUS,
                    f"id {ident} is ambiguous: retired ids {others} fit the returning "
                    "animal about as well",
                    (ident, *found.rivals),
                )
            )
        return ident

    def remember_bones(self, ids: Sequence[int], lengths: np.ndarray) -> None:
        """Keep the learned bone lengths ``(len(ids), B)`` of ``ids`` (NaN: not learned;
        earlier ones are kept there) for a known group's re-identification.

        The fusion passes every identity's before each :meth:`associate`: a
        provisional return is decided again once its own are learned.
        """
        if not self.known_group:
            return
        for ident, new in zip(ids, np.asarray(lengths, dtype=np.float64), strict=True):
            key = int(ident)
            old = self._bones.get(key, new)
            self._bones[key] = np.where(np.isfinite(new), new, old)
            if key in self._departed:
                self._departed[key].bones = self._bones[key]
            if key in self._provisional:
                self._provisional[key].learned = new

    def _provisional_groups(self) -> list[set[int]]:
        """The provisional returns in groups linked by shared candidates."""
        groups: list[set[int]] = []
        for i, p in self._provisional.items():
            linked = {i, *(c for c in p.candidates if c in self._provisional)}
            for c in p.candidates:
                linked |= {j for j, q in self._provisional.items() if c in q.candidates}
            joined = [g for g in groups if g & linked]
            groups = [g for g in groups if not g & linked] + [linked.union(*joined)]
        return groups

    def _settle(self, events: list[IdentityEvent]) -> dict[int, int]:
        """Decide again the provisional returns whose bones are learned again.

        Returns which identity each animal found to be another had -> the one it is now.
        """
        # Half the bones: enough to compare by their median, and the well-seen half is
        # learned within about the same frames (a rarely seen keypoint must not hold it up).
        learned = {
            i
            for i, p in self._provisional.items()
            if np.isfinite(p.learned).sum() >= max(1, len(p.learned) // 2)
        }
        # Returns that share candidates are decided together, once all of them can be.
        ready = {
            i: self._provisional[i]
            for group in self._provisional_groups()
            if group <= learned
            for i in group
        }
        if not ready:
            return {}
        records = {**self._departed, **{i: p.before for i, p in ready.items()}}
        decided = settle(
            {i: p.learned for i, p in ready.items()},
            {i: p.candidates for i, p in ready.items()},
            records,
            self.config.reidentify_bone_margin,
        )
        renamed = {d.provisional: d.ident for d in decided if d.ident != d.provisional}
        moved = {old: (self._identities.pop(old), self._id_to_track.pop(old)) for old in renamed}
        for old, new in renamed.items():
            state, tracks = moved[old]
            self._identities[new], self._id_to_track[new] = state, tracks
            for cam, track in tracks.items():
                self._track_to_id[cam][track] = new
            self._departed.pop(new, None)
            learned = ready[old].learned
            self._bones[new] = np.where(np.isfinite(learned), learned, records[new].bones)
        for old in set(renamed) - set(renamed.values()):
            self._departed[old] = ready[old].before
            self._bones[old] = ready[old].before.bones
        for d in decided:
            p = self._provisional.pop(d.provisional)
            fit = f"its bones, learned again, are {d.mismatch:.1%} off id {d.ident}'s"
            if d.ident != d.provisional:
                events.append(
                    IdentityEvent(
                        IdentityEventKind.RESTORED,
                        f"id {d.provisional} is id {d.ident} ({fit}; "
                        f"id {d.provisional} is retired again)",
                        (d.ident, d.provisional),
                    )
                )
            elif p.published:
                events.append(
                    IdentityEvent(
                        IdentityEventKind.RESTORED,
                        f"id {d.ident} stands ({fit})",
                        (d.ident, d.provisional),
                    )
                )
            if d.rivals and (p.published or d.ident != d.provisional):
                others = ", ".join(str(i) for i in d.rivals)
                events.append(
                    IdentityEvent(
                        IdentityEventKind.AMBIGUOUS,
                        f"id {d.ident} is still ambiguous: ids {others} fit its learned "
                        "bones about as well",
                        (d.ident, *d.rivals),
                    )
                )
        return renamed

    def _retire(
        self,
        ident: int,
        reason: str,
        events: list[IdentityEvent],
        kind: IdentityEventKind = IdentityEventKind.RETIRED,
    ) -> None:
        for cam, track in list(self._id_to_track.get(ident, {}).items()):
            self._unbind(cam, track, "identity retired", events)
        state = self._identities.pop(ident)
        self._id_to_track.pop(ident, None)
        self._provisional.pop(ident, None)
        if self.known_group:
            self._departed[ident] = Departed(
                ident,
                state.last_pose,
                state.last_seen_ns,
                self._bones.get(ident, np.full(len(self.skeleton.bones), np.nan)),
            )
        events.append(IdentityEvent(kind, f"retired id {ident} ({reason})", (ident,)))

    # the per-frame-set step ---------------------------------------------

    def associate(
        self, stamp_ns: int, views: Mapping[str, Detections], predicted: np.ndarray | None = None
    ) -> Association:
        """Decide which detection feeds which identity in this frame set.

        Args:
            stamp_ns: frame-set stamp.
            views: camera name -> tracked detections; cameras not in the rig are ignored.
            predicted: ``(M, K, 3)`` predicted poses of :attr:`ids` at ``stamp_ns``
                (NaN where unknown); needed in ``reassociate`` mode.
        """
        events: list[IdentityEvent] = []
        ids_before = self.ids
        if predicted is None:
            predicted = np.full((len(ids_before), 0, 3), np.nan)
        predicted = np.asarray(predicted, dtype=np.float64)
        if len(predicted) != len(ids_before):
            raise ValueError(
                f"{len(predicted)} predicted poses for {len(ids_before)} identities; "
                "pass one per identity of .ids, in that order"
            )
        retired = self._retire_stale(stamp_ns, events) + self._dissolve_disagreeing(events)
        renamed = self._settle(events) if self._provisional else {}
        if retired or renamed:
            # Each identity left keeps its prediction; one an animal was found to be
            # takes over that animal's.
            was = {new: old for old, new in renamed.items()}
            row = {int(i): m for m, i in enumerate(ids_before)}
            predicted = predicted[[row[was.get(int(i), int(i))] for i in self.ids]]
        if self.config.mode == "cluster_once":
            assigned, new_ids = self._follow_bindings(stamp_ns, views, predicted, events)
        elif self.config.mode == "paper":
            assigned, new_ids = self._paper_step(stamp_ns, views, events)
        else:
            assigned, new_ids = self._reassociate(stamp_ns, views, predicted, events)
        ids = self.ids
        det_index = np.full((len(self.rig), len(ids)), -1, dtype=np.intp)
        costs = np.full((len(self.rig), len(ids)), np.nan)
        col = {int(i): m for m, i in enumerate(ids)}
        for c, name in enumerate(self.rig.names):
            for ident, (j, px) in assigned.get(name, {}).items():
                det_index[c, col[ident]] = j
                costs[c, col[ident]] = px
        return Association(
            ids, det_index, costs, [*renamed.values(), *new_ids], [*retired, *renamed], events
        )

    def observe(
        self,
        ids: np.ndarray,
        seen: np.ndarray,
        stamp_ns: int,
        poses: np.ndarray,
        disagreement: np.ndarray | None = None,
        views: np.ndarray | None = None,
    ) -> None:
        """Record which identities were triangulated at ``stamp_ns``, and where (``(M, K, 3)``).

        ``disagreement`` ``(M,)``: mean reprojection error of each identity's
        triangulated keypoints in box sizes (NaN: not triangulated; default:
        agreeing); ``views`` ``(M,)``: the most views any of its keypoints was
        triangulated from (default 2). Together they confirm identities and
        mark those to dissolve.
        """
        cfg = self.config
        ids = np.asarray(ids).tolist()
        seen = np.asarray(seen, bool).tolist()
        # As Python lists: the loop below reads them element by element.
        disagreement = (
            [0.0] * len(ids) if disagreement is None else np.asarray(disagreement).tolist()
        )
        views = [2] * len(ids) if views is None else np.asarray(views).tolist()
        # A third view is an independent check of a two-view pairing; a smaller rig has none.
        by_views = len(self.rig) >= 3
        for m, (ident, s) in enumerate(zip(ids, seen, strict=True)):
            st = self._identities.get(ident)
            if st is None:
                continue
            st.confidence += self._alpha * (float(s) - st.confidence)
            if not s:
                continue
            st.last_seen_ns = stamp_ns
            st.last_pose = poses[m]
            if disagreement[m] > cfg.max_view_disagreement:
                st.agreeing, st.disagreeing = 0, st.disagreeing + 1
                continue
            st.agreeing, st.disagreeing = st.agreeing + 1, 0
            if st.agreeing >= self.confirm_frames or (by_views and views[m] >= 3):
                st.confirmed = True

    def confirmed(self, ids: np.ndarray) -> np.ndarray:
        """Whether each identity has been confirmed (by a third view or consistent frames)."""
        return np.array([self._identities[int(i)].confirmed for i in ids], dtype=bool)

    def _retire_stale(self, stamp_ns: int, events: list[IdentityEvent]) -> list[int]:
        if self.config.mode != "reassociate":  # neither the paper nor cluster_once retires
            return []
        limit = self.config.retire_after_s * 1e9
        stale = [i for i, s in self._identities.items() if stamp_ns - s.last_seen_ns > limit]
        for i in stale:
            self._retire(
                i,
                f"unseen for {(stamp_ns - self._identities[i].last_seen_ns) * 1e-9:.1f} s",
                events,
            )
        return stale

    def _dissolve_disagreeing(self, events: list[IdentityEvent]) -> list[int]:
        """Retire identities whose views disagreed too long; their tracks become free."""
        if self.config.mode != "reassociate":
            return []
        limit = self.config.dissolve_frames
        bad = [i for i, s in self._identities.items() if s.disagreeing >= limit]
        for i in bad:
            self._retire(
                i,
                f"dissolved: its views disagreed for {limit} frame sets",
                events,
                IdentityEventKind.DISSOLVED,
            )
        return bad

    def _tracked(self, views: Mapping[str, Detections]) -> dict[str, Detections]:
        return {n: views[n] for n in self.rig.names if n in views}

    def _found_from_clusters(
        self,
        stamp_ns: int,
        views: Mapping[str, Detections],
        allowed: Mapping[str, np.ndarray],
        reason: str,
        events: list[IdentityEvent],
        assigned: dict[str, dict[int, tuple[int, float]]],
        predicted: np.ndarray,
        ids: np.ndarray,
    ) -> list[int]:
        """Cluster the allowed detections; a cluster re-acquires a lost identity or founds one."""
        new_ids = []
        gates = self.gates
        clusters = cluster_detections(self.rig, views, self.config, allowed, gates)
        if not clusters:
            return new_ids
        near = np.full((len(clusters), len(ids)), np.nan)
        reach_m = self._reach_m(stamp_ns, ids)
        if len(ids):
            # Where the filter has given up predicting, the last triangulated pose still
            # says where the animal was: re-acquire it there rather than found a duplicate.
            ref = np.full((len(ids), self._num_keypoints(clusters), 3), np.nan)
            for m, i in enumerate(ids.tolist()):
                last = self._identities[i].last_pose
                if last is not None:
                    ref[m] = last
            if predicted.shape[1]:
                ref = np.where(np.isfinite(predicted).all(-1, keepdims=True), predicted, ref)
            near = mean_pose_distance(np.stack([c.pose for c in clusters]), ref)
        views_of = {int(i): sum(int(i) in a for a in assigned.values()) for i in ids}
        for k, cl in enumerate(clusters):
            target = None
            if len(ids):
                with np.errstate(invalid="ignore"):
                    m = int(np.nanargmin(np.where(np.isfinite(near[k]), near[k], np.inf)))
                if near[k, m] < gates.new_identity_min_separation_m + reach_m[m]:
                    target = int(ids[m])
                    if views_of[target] >= self.config.min_views_new:
                        continue  # an identity already triangulated: stray detections of it
            if target is None:
                target = self._found(stamp_ns, cl, reason, events)
                if target is None:
                    continue  # a known group, all present: no animal left for it to be
                new_ids.append(target)
            for cam, j in cl.members.items():
                if target in assigned.setdefault(cam, {}):
                    continue
                assigned[cam][target] = (j, np.nan)
                track = int(views[cam].track_ids[j])
                if track >= 0 and track not in self._track_to_id[cam]:
                    self._bind(cam, track, target, np.nan, events)
        return new_ids

    @staticmethod
    def _num_keypoints(clusters: list[Cluster]) -> int:
        return clusters[0].pose.shape[0]

    def _follow_bindings(self, stamp_ns, views, predicted, events):
        views = self._tracked(views)
        assigned: dict[str, dict[int, tuple[int, float]]] = {}
        new_ids: list[int] = []
        if not self._bound_once:
            allowed = {n: d.track_ids >= 0 for n, d in views.items()}
            new_ids = self._found_from_clusters(
                stamp_ns, views, allowed, "first frame", events, assigned, predicted, self.ids
            )
            self._bound_once = bool(new_ids)
            return assigned, new_ids
        ids = self.ids
        view_costs = self._view_costs(views, predicted)
        for name, det in views.items():
            binding = self._track_to_id[name]
            hits = [(j, binding[t]) for j, t in enumerate(det.track_ids.tolist()) if t in binding]
            if not hits:
                continue
            px = np.full(len(hits), np.nan)
            if name in view_costs:
                rows = np.searchsorted(ids, [h[1] for h in hits])
                px = view_costs[name][0][rows, [h[0] for h in hits]]
            assigned[name] = {ident: (j, float(p)) for (j, ident), p in zip(hits, px, strict=True)}
            for ident, (_, p) in assigned[name].items():
                if np.isfinite(p):
                    self._identities[ident].costs[name] = float(p)
        return assigned, new_ids

    @property
    def paper_failure(self) -> PaperFailure | None:
        """In ``paper`` mode, where upstream's code would have stopped (None: it runs on)."""
        return self._paper.failure if self._paper is not None else None

    @property
    def paper_frame(self) -> int:
        """In ``paper`` mode, the index of the last frame set matched since the start (-1: none)."""
        return self._paper.frame if self._paper is not None else -1

    def _paper_step(self, stamp_ns, views, events):
        """Upstream's bindings (:class:`~muppet3d_ros.core.paper.PaperMatcher`) as identities."""
        views = self._tracked(views)
        rows = self._paper.step(self.rig, views)
        new_ids: list[int] = []
        for name in self.rig.names:
            for g, track in self._paper.bound[name].items():
                ident = self._paper_ids.get(g)
                if ident is None:
                    ident = self._new_identity(stamp_ns, "paper matching", events)
                    self._paper_ids[g] = ident
                    new_ids.append(ident)
                if self._track_to_id[name].get(track) != ident:
                    self._bind(name, track, ident, np.nan, events)
        assigned = {
            name: {self._paper_ids[g]: (j, np.nan) for g, j in rows[name].items()}
            for name in self.rig.names
        }
        return assigned, new_ids

    def _reach_m(self, stamp_ns: int, ids: np.ndarray) -> np.ndarray:
        """How far each identity can have gone from its prediction since it was last seen (m).

        At the animal's top speed (``reidentify_max_speed_m_s``) over the real time
        since, so gates follow the interval between fused frame sets, not a camera rate.
        """
        unseen_s = [
            max(0, stamp_ns - self._identities[i].last_seen_ns) * 1e-9 for i in ids.tolist()
        ]
        return self.gates.reidentify_max_speed_m_s * np.array(unseen_s, dtype=np.float64)

    def _view_costs(
        self, views: Mapping[str, Detections], predicted: np.ndarray
    ) -> dict[str, tuple[np.ndarray, np.ndarray]]:
        """:func:`reprojection_costs` of every view with detections, all views in one pass.

        The views' detections are stacked, padded with keypoints of no confidence
        (never valid, so a padded column costs inf) and cut off again per view.
        """
        names = [n for n, d in views.items() if len(d)]
        if not (names and len(predicted) and predicted.shape[1]):
            return {}
        uv = self.rig.project(predicted)[[self.rig.index(n) for n in names]]
        sizes = [len(views[n]) for n in names]
        kp = np.full((len(names), max(sizes), *predicted.shape[1:2], 3), np.nan)
        boxes = np.ones((len(names), max(sizes), 4))
        for v, n in enumerate(names):
            kp[v, : sizes[v]] = views[n].keypoints
            boxes[v, : sizes[v]] = views[n].boxes
        px, cost = _costs(uv, kp, boxes, self.config)
        return {n: (px[v, :, : sizes[v]], cost[v, :, : sizes[v]]) for v, n in enumerate(names)}

    def _reassociate(self, stamp_ns, views, predicted, events):
        cfg = self.config
        views = self._tracked(views)
        ids = self.ids
        col = {int(i): m for m, i in enumerate(ids)}
        assigned: dict[str, dict[int, tuple[int, float]]] = {}
        unexplained: dict[str, np.ndarray] = {}
        view_costs = self._view_costs(views, predicted)
        # In box sizes, about one body length each.
        reach_m, body_m = self._reach_m(stamp_ns, ids), self.skeleton.body_length_m
        for name, det in views.items():
            n = len(det)
            binding = self._track_to_id[name]
            tracks = det.track_ids.tolist()
            free = np.ones(n, bool)
            if name in view_costs:
                px, cost = view_costs[name]
                bound_col = np.array([col.get(binding.get(t, -1), -1) for t in tracks])
                has = bound_col >= 0
                cost[bound_col[has], np.nonzero(has)[0]] -= cfg.keep_bonus
                feasible = cost <= cfg.match_gate + reach_m[:, None] / body_m
                rows, cols = linear_sum_assignment(np.where(feasible, cost, _INFEASIBLE))
                ok = feasible[rows, cols]
                rows, cols = rows[ok], cols[ok]
                # As Python numbers in one conversion each, not element by element.
                assigned[name] = dict(
                    zip(
                        ids[rows].tolist(),
                        zip(cols.tolist(), px[rows, cols].tolist(), strict=True),
                        strict=True,
                    )
                )
                free[cols] = False
                self._update_bindings(name, det, assigned[name], events)
            present = {t for t in tracks if t >= 0}
            for key in [k for k in self._disagree if k[0] == name and k[1] not in present]:
                del self._disagree[key]
            # A detection of a track bound elsewhere is that identity's business, not a newcomer.
            unbound = np.array([t >= 0 and t not in binding for t in tracks], bool)
            ok_track = det.confirmed if cfg.require_confirmed_tracks else np.ones(n, bool)
            unexplained[name] = free & unbound & ok_track
        new_ids = self._found_from_clusters(
            stamp_ns,
            views,
            unexplained,
            "late entry" if self._bound_once else "first frame",
            events,
            assigned,
            predicted,
            ids,
        )
        self._bound_once |= bool(self._identities)
        return assigned, new_ids

    def _update_bindings(
        self, name: str, det: Detections, assigned: dict[int, tuple[int, float]], events
    ) -> None:
        """Hysteresis of one view's bindings given its assignment."""
        cfg = self.config
        binding = self._track_to_id[name]
        tracks = det.track_ids.tolist()
        by_det = {j: ident for ident, (j, _) in assigned.items()}
        present = {t: j for j, t in enumerate(tracks) if t >= 0}
        # Bound tracks: agree, or count towards a switch.
        for track, j in present.items():
            ident = binding.get(track)
            if ident is None:
                continue
            if by_det.get(j) == ident:
                self._disagree.pop((name, track), None)
                self._identities[ident].costs[name] = assigned[ident][1]
                continue
            run = self._disagree.get((name, track), 0) + 1
            self._disagree[(name, track)] = run
            if run >= cfg.switch_frames:
                self._unbind(name, track, "switch detected", events)
        # Unbound tracks assigned to an identity whose slot in this view is free
        # (never bound, or its bound track is not in this view any more).
        for j, ident in sorted(by_det.items()):
            track = tracks[j]
            if track < 0 or track in binding:
                continue
            slot = self._id_to_track.get(ident, {}).get(name)
            if slot is None or slot not in present:
                self._bind(name, track, ident, assigned[ident][1], events)
