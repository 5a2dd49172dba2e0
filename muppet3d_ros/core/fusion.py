"""One fusion step per synchronised frame set: identities, triangulation, 3D smoothing.

For each frame set: predict every identity's pose at the set's stamp
(:class:`~muppet3d_ros.core.smoothing.PoseFilterBank`), decide which detection of
which view feeds which identity
(:class:`~muppet3d_ros.core.identity.IdentityManager`), triangulate all
identities' keypoints from all views in one batch
(:func:`~muppet3d_ros.core.triangulation.triangulate`; in the ``paper`` identity
mode the paper code's :func:`~muppet3d_ros.core.paper.triangulate_paper`), and fuse the result into
the identities' filters, all in one batch. Pure numpy, deterministic, memory bounded by the active
identities.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, ClassVar, Protocol

import numpy as np
import yaml

from .camera import Rig
from .config_docs import flat_fields
from .detections import Detections, box_size
from .identity import Association, IdentityConfig, IdentityManager
from .identity_events import IdentityEvent, IdentityEventKind
from .keypoints import PIGEON, Skeleton, SkeletonError
from .paper import triangulate_paper
from .skeleton import SkeletonBank, SkeletonConfig
from .smoothing import FilterSnapshot, PoseFilterBank, SmoothingConfig
from .triangulation import (
    DEFAULT_GATE_REFERENCE_WIDTH,
    DEFAULT_MIN_CONFIDENCE,
    DEFAULT_MIN_GATE_PX,
    DEFAULT_OUTLIER_SCALE,
    DEFAULT_REPROJ_GATE_PX,
    DEFAULT_WEIGHT_FLOOR,
    triangulate,
)
from .view_consistency import ViewConsistency, ViewConsistencyConfig
from .world import FloorEstimator, WorldConfig, WorldFrame, resolve_world

STATE_TENTATIVE = 0
STATE_CONFIRMED = 1
STATE_COASTING = 2


# Views closer than this to the frame set's stamp are taken as simultaneous.
MIN_SHUTTER_OFFSET_S = 0.0005


@dataclass
class TriangulationConfig:
    """The keyword arguments of :func:`~muppet3d_ros.core.triangulation.triangulate`.

    Attributes:
        min_views: fewest views a keypoint needs (>= 2); fewer leave it missing.
        reproj_gate_px: reprojection error (pixels of a ``gate_reference_width``-wide
            image) above which a view is an outlier.
        min_confidence: keypoint confidence below which a view is not used.
        refine: a few Gauss-Newton steps on the weighted reprojection error.
        weight_floor: lowest weight of a used view, in [0, 1]; 0 weighs by the raw
            confidence.
        gate_reference_width: each camera's gates scale with its image width over
            this; 0 keeps them in pixels.
        outlier_scale: a view is an outlier while its error exceeds this many times
            the frame's median error (of keypoints seen three times or more).
        min_gate_px: lowest outlier bound (pixels of a ``gate_reference_width``-wide
            image), so near-perfect views are not shed for a pixel of noise.
        learn_weights: weigh views by how well their confidences predicted their
            residuals, not by the raw confidence alone.
    """

    min_views: int = 2
    reproj_gate_px: float = DEFAULT_REPROJ_GATE_PX
    min_confidence: float = DEFAULT_MIN_CONFIDENCE
    refine: bool = True
    weight_floor: float = DEFAULT_WEIGHT_FLOOR
    gate_reference_width: float = DEFAULT_GATE_REFERENCE_WIDTH
    outlier_scale: float = DEFAULT_OUTLIER_SCALE
    min_gate_px: float = DEFAULT_MIN_GATE_PX
    learn_weights: bool = True


@dataclass
class FusionConfig:
    """All algorithm parameters of :class:`Fusion`, in sections.

    Attributes:
        identity: cross-view identity matching (:class:`IdentityConfig`).
        triangulation: :class:`TriangulationConfig`.
        smoothing: the 3D Kalman filter (:class:`SmoothingConfig`).
        skeleton: learned bone lengths that place few-view keypoints
            (:class:`~muppet3d_ros.core.skeleton.SkeletonConfig`).
        confirm_frames: consecutive frame sets of agreeing views that confirm a
            new identity (one frame set with three agreeing views does, on a rig
            of three or more cameras); until then it is reported tentative.
        confidence_window: frame sets over which an identity's confidence (share
            of frame sets triangulated, exponentially weighted) is averaged.
        motion_compensation: move each view taken away from the frame set's
            stamp (free-running shutters) to that stamp with the identity's
            filtered velocity before triangulating (see :meth:`Fusion.step`).
        world: the world frame's up axis and floor
            (:class:`~muppet3d_ros.core.world.WorldConfig`).
        consistency: how far each camera's views land from what the others
            agree on (:class:`~muppet3d_ros.core.view_consistency.ViewConsistencyConfig`);
            a camera that keeps disagreeing is down-weighted, then left out.
        check_consistency: run that check (not in ``paper`` mode, which
            triangulates as upstream does).
    """

    identity: IdentityConfig = field(default_factory=IdentityConfig)
    triangulation: TriangulationConfig = field(default_factory=TriangulationConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    skeleton: SkeletonConfig = field(default_factory=SkeletonConfig)
    world: WorldConfig = field(default_factory=WorldConfig)
    consistency: ViewConsistencyConfig = field(default_factory=ViewConsistencyConfig)
    check_consistency: bool = True
    confirm_frames: int = 3
    confidence_window: int = 30
    motion_compensation: bool = True

    _SECTIONS: ClassVar[dict[str, type]] = {
        "identity": IdentityConfig,
        "triangulation": TriangulationConfig,
        "smoothing": SmoothingConfig,
        "skeleton": SkeletonConfig,
        "world": WorldConfig,
        "consistency": ViewConsistencyConfig,
    }

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> FusionConfig:
        """Build from nested sections (``{"identity": {"mode": ...}}``) or dotted keys
        (``{"identity.mode": ...}``, as ROS parameters arrive); unknown keys are an error.
        """
        nested: dict[str, Any] = {}
        for key, value in values.items():
            section, _, name = str(key).partition(".")
            if name:
                nested.setdefault(section, {})[name] = value
            elif isinstance(value, Mapping):
                nested.setdefault(section, {}).update(value)
            else:
                nested[section] = value
        kwargs: dict[str, Any] = {}
        top = [f.name for f in fields(cls)]
        for key, value in nested.items():
            if key in cls._SECTIONS:
                section_cls = cls._SECTIONS[key]
                known = {f.name for f in fields(section_cls)}
                unknown = sorted(set(value) - known)
                if unknown:
                    raise ValueError(
                        f"fusion config section {key!r}: unknown keys {unknown}; "
                        f"known: {sorted(known)}"
                    )
                kwargs[key] = section_cls(**value)
            elif key in top:
                kwargs[key] = value
            else:
                raise ValueError(f"fusion config: unknown key {key!r}; known: {sorted(top)}")
        return cls(**kwargs)

    @classmethod
    def from_yaml(cls, path: str | Path, node: str = "fusion_node") -> FusionConfig:
        """Read the ``algorithm`` block of a ROS parameter file's ``node`` (or ``/**``) entry.

        ``<node>: {ros__parameters: {algorithm: {identity: {...}, ...}}}``.
        """
        data = yaml.safe_load(Path(path).read_text()) or {}
        for key in (node, f"/{node}", "/**"):
            params = (data.get(key) or {}).get("ros__parameters", {})
            if "algorithm" in params:
                return cls.from_dict(params["algorithm"])
        raise ValueError(
            f"{path}: no '{node}: ros__parameters: algorithm:' block; "
            "see config/fusion.yaml for the expected layout"
        )


class FrameSetLike(Protocol):
    """What :meth:`Fusion.step` needs of a frame set (:class:`~muppet3d_ros.core.sync.FrameSet`)."""

    stamp_ns: int
    views: dict[str, Detections]


@dataclass
class FusionOutput:
    """Fused 3D poses of one frame set.

    Attributes:
        stamp_ns: the frame set's stamp.
        ids: ``(M,)`` int64 global identities, ascending.
        keypoints: ``(M, K, 3)`` filtered keypoints in metres (world), NaN where missing.
        confidence: ``(M, K)`` mean confidence of the views used, 0 where not triangulated.
        num_views: ``(M, K)`` views used per keypoint, 0 where not triangulated.
        reproj_error: ``(M,)`` mean reprojection error (px) of the triangulated
            keypoints, NaN where none.
        state: ``(M,)`` uint8: 0 tentative, 1 confirmed, 2 coasting.
        table: identity -> ``{"tracks": {camera: track}, "costs": {camera: px},
            "confidence": c}``.
        table_changed: whether the identity table changed in this step.
        events: the table's changes (:class:`~muppet3d_ros.core.identity_events.IdentityEvent`:
            text, kind and identities).
        problems: bad input met in this step (and skipped), human readable.
        world: the world frame's up axis and floor as known after this step.
        camera_health: per camera, how far its views land from what the other
            cameras agree on, and whether it is flagged
            (:meth:`~muppet3d_ros.core.view_consistency.ViewConsistency.summary`);
            empty where the check is off.
        motion: the 3D filters after this step, rows as ``ids``: velocities,
            covariances, and what :func:`~muppet3d_ros.core.predict.predict_to`
            needs to predict the poses to a later instant.
    """

    stamp_ns: int
    ids: np.ndarray
    keypoints: np.ndarray
    confidence: np.ndarray
    num_views: np.ndarray
    reproj_error: np.ndarray
    state: np.ndarray
    table: dict[int, dict[str, Any]]
    table_changed: bool
    events: list[IdentityEvent]
    problems: list[str] = field(default_factory=list)
    world: WorldFrame = field(default_factory=WorldFrame)
    camera_health: dict[str, dict[str, Any]] = field(default_factory=dict)
    motion: FilterSnapshot | None = None


#: Dotted parameters (prefixes) a running :class:`Fusion` keeps from its start: the
#: identity mode and its paper settings, the smoothing filters, the confidence
#: window and the skeleton's first-sample store are built once from them.
FIXED_ONCE_RUNNING = (
    "identity.mode",
    "identity.num_animals",
    "identity.paper_",
    "smoothing.",
    "confidence_window",
    "skeleton.min_samples",
    "world.",
    "consistency.",
)


def fixed_once_running(name: str) -> bool:
    """Whether the dotted parameter ``name`` (``"skeleton.enabled"``) is fixed at start-up."""
    return name.startswith(FIXED_ONCE_RUNNING)


def _differs(a: Any, b: Any) -> bool:
    """``a != b``, where two NaNs (a parameter's "not given") are the same."""
    both_nan = isinstance(a, float) and isinstance(b, float) and a != a and b != b
    return not both_nan and a != b


class Fusion:
    """Per-frame-set fusion of tracked 2D poses of several cameras into 3D poses with identities.

    ``skeleton`` is the animals' keypoint layout: every view's keypoints are
    taken in its order (reordered by name where a view declares another
    order), and the distance gates, filter noise and bone tolerances, tuned on
    pigeons, are scaled by its size (the filter's acceleration noise is the
    skeleton's ``motion.accel_std`` where it gives one).
    """

    def __init__(self, rig: Rig, config: FusionConfig | None = None, skeleton: Skeleton = PIGEON):
        self.rig = rig
        self.config = config or FusionConfig()
        self.skeleton = skeleton
        self.identity = IdentityManager(
            rig,
            self.config.identity,
            self.config.confidence_window,
            self.config.confirm_frames,
            skeleton,
        )
        self.counters: dict[str, int] = {"frame_sets": 0, "unknown_camera": 0, "bad_keypoints": 0}
        smoothing = self.config.smoothing.scaled(skeleton.scale)
        if skeleton.accel_std is not None:  # the animal's own motion prior
            smoothing = replace(smoothing, accel_std=skeleton.accel_std)
        self._filters = PoseFilterBank(smoothing, skeleton.num_keypoints)
        self._skeleton = SkeletonBank(self.config.skeleton, skeleton)
        k = skeleton.num_keypoints
        self._no_detection = np.concatenate(
            [np.full((1, k, 2), np.nan), np.zeros((1, k, 1))], axis=-1
        )
        self._set_world()
        self._new_consistency()

    def _new_consistency(self) -> None:
        """A camera check for the current rig; its summary is kept until it next updates."""
        self._consistency = ViewConsistency(self.rig.names, self.config.consistency)
        self._health = self._consistency.summary()

    def _set_world(self) -> None:
        """The world frame from the parameters and the calibration; an estimator for the rest."""
        self.world = resolve_world(self.config.world, self.rig.world)
        self.identity.world = self.world
        self._floor = (
            FloorEstimator(
                self.config.world,
                np.array([c.center for c in self.rig]),
                self.skeleton.body_length_m,
            )
            if self.config.world.estimate and not self.world.known
            else None
        )

    def _learn_world(self, poses: np.ndarray) -> list[IdentityEvent]:
        """Feed the floor estimator confirmed poses; once it has an estimate, use it."""
        if self._floor is None:
            return []
        self._floor.add(poses)
        found = self._floor.estimate(self.world.up)
        if found is None:
            return []
        self.world = found
        self.identity.world = found
        self._floor = None
        return [IdentityEvent(IdentityEventKind.WORLD_FRAME, f"world frame: {found.describe()}")]

    def reset(self) -> None:
        """Forget all identities and filters (a restarted source); IDs are not reused."""
        self.identity.reset()
        self._filters.remove(self._filters.ids)
        self._skeleton.remove(self._skeleton.ids)

    def reconfigure(self, config: FusionConfig) -> None:
        """Fuse with ``config`` from the next frame set on, keeping identities and filters.

        Raises:
            ValueError: ``config`` changes a parameter of :data:`FIXED_ONCE_RUNNING`
                (nothing is applied then).
        """
        old = flat_fields(self.config)
        new = flat_fields(config)
        fixed = [k for k, v in new.items() if _differs(v, old[k]) and fixed_once_running(k)]
        if fixed:
            raise ValueError(
                f"{fixed} cannot change while the fusion runs: what they configure is "
                "built at start-up; restart the fusion with the new values"
            )
        self.config = config
        self.identity.config = config.identity
        self.identity.confirm_frames = config.confirm_frames
        self._skeleton.config = config.skeleton

    def set_rig(self, rig: Rig) -> None:
        """Fuse with new cameras (a new calibration) from the next frame set on.

        The identities and their bindings were judged through the old cameras, so
        they are forgotten as in :meth:`reset`; IDs keep counting up.
        """
        self.rig = rig
        self.identity.rig = rig
        self._set_world()
        self._new_consistency()
        self.reset()

    def _clean_views(
        self, views: Mapping[str, Detections], problems: list[str]
    ) -> dict[str, Detections]:
        out = {}
        for name, det in views.items():
            if name not in self.rig.names:
                self.counters["unknown_camera"] += 1
                problems.append(
                    f"view {name!r} is not a camera of the rig {self.rig.names}; skipped "
                    "(check the calibration and the tracker namespaces)"
                )
                continue
            if tuple(det.keypoint_names) != self.skeleton.keypoints:
                try:
                    det = det.reordered(self.skeleton)
                except SkeletonError as exc:
                    self.counters["bad_keypoints"] += 1
                    problems.append(f"view {name!r}: {exc}; skipped")
                    continue
            out[name] = det
        return out

    def step(self, frame_set: FrameSetLike) -> FusionOutput:
        """Fuse one frame set (see the module docstring)."""
        cfg = self.config
        t = int(frame_set.stamp_ns)
        problems: list[str] = []
        views = self._clean_views(frame_set.views, problems)
        self.counters["frame_sets"] += 1

        # The bank's rows are the identities, ascending, like IdentityManager.ids.
        predicted = self._filters.predict(t)
        predicted_ids = self._filters.ids
        if self.identity.known_group:  # which retired identity a returning animal is
            self.identity.remember_bones(predicted_ids, self._skeleton.lengths(predicted_ids))
        assoc = self.identity.associate(t, views, predicted)
        self._filters.remove(assoc.retired_ids)
        self._filters.add(assoc.new_ids)
        self._skeleton.remove(assoc.retired_ids)
        self._skeleton.add(assoc.new_ids)
        if not np.array_equal(self._filters.ids, assoc.ids):
            raise RuntimeError(
                f"filters of identities {self._filters.ids.tolist()} do not match the "
                f"identity table {assoc.ids.tolist()}; reset the fusion through Fusion.reset"
            )

        pixels, conf, sizes = self._gather(assoc, views)
        checked = cfg.check_consistency and cfg.identity.mode != "paper"
        if checked:
            if self.counters["frame_sets"] % cfg.consistency.interval == 0:
                seen = np.isfinite(pixels).all(-1) & (conf > 0)
                self._consistency.update(self.rig, pixels, seen)
                # The summary changes only here: built once, not per frame set.
                self._health = self._consistency.summary()
            weights = self._consistency.weights
            if (weights < 1).any():  # a camera whose views keep landing off the others'
                conf = conf * weights[:, None, None]
        # Each identity's prediction in the rows of the association (NaN for new ones).
        prior = _rows_of(assoc.ids, predicted_ids, predicted)
        if cfg.motion_compensation and cfg.identity.mode != "paper":
            pixels = self._to_set_instant(pixels, views, t, prior)
        if cfg.identity.mode == "paper":
            # The paper's code triangulates every keypoint with pixels, whatever its
            # confidence, and ignores the triangulation section.
            tri = triangulate_paper(self.rig, pixels)
        else:
            # TriangulationConfig's fields are triangulate's keyword arguments.
            tri = triangulate(self.rig, pixels, conf, **vars(cfg.triangulation))
        triangulated = np.isfinite(tri.points).all(axis=-1)  # (M, K)
        used_conf = np.where(tri.used, conf, 0.0).sum(axis=0)
        nv = tri.num_views.astype(np.int64)
        kp_conf = np.where(triangulated, used_conf / np.maximum(nv, 1), 0.0)
        points = tri.points
        if cfg.identity.mode != "paper":
            points, kp_conf, placed = self._skeleton.place(points, nv, kp_conf, prior)
            self._skeleton.learn(tri.points, nv)
        else:
            placed = np.zeros(nv.shape, bool)
        # Three views that agree outweigh the motion model (two can share one wrong point).
        smoothed = self._filters.step(t, points, kp_conf, trusted=(nv >= 3) & ~placed)
        if cfg.identity.mode == "paper":
            # Upstream reports (and its evaluation scores) the raw triangulation.
            smoothed = points
            failure = self.identity.paper_failure
            if failure is not None and failure.frame == self.identity.paper_frame:
                problems.append(str(failure))
        seen = triangulated.any(axis=1)
        err = np.where(triangulated, tri.reproj_error, 0.0).sum(axis=1)
        n_tri = triangulated.sum(axis=1)
        assigned = assoc.det_index >= 0
        with np.errstate(invalid="ignore", divide="ignore"):
            reproj = np.where(n_tri > 0, err / n_tri, np.nan)
            # In box sizes, as the matching gate: the same on any camera and at any distance.
            size = np.where(assigned, sizes, 0.0).sum(0) / assigned.sum(0)
            disagreement = reproj / size
        self.identity.observe(assoc.ids, seen, t, points, disagreement, nv.max(axis=1, initial=0))
        state = np.where(
            seen,
            np.where(self.identity.confirmed(assoc.ids), STATE_CONFIRMED, STATE_TENTATIVE),
            STATE_COASTING,
        ).astype(np.uint8)
        events = assoc.events + self._learn_world(points[state == STATE_CONFIRMED])
        return FusionOutput(
            stamp_ns=t,
            ids=assoc.ids,
            keypoints=smoothed,
            confidence=kp_conf,
            num_views=np.where(triangulated, nv, 0),
            reproj_error=reproj,
            state=state,
            table=self.identity.table(),
            table_changed=assoc.changed,
            events=events,
            problems=problems,
            world=self.world,
            camera_health=self._health if checked else {},
            motion=self._filters.snapshot(),
        )

    def _to_set_instant(
        self, pixels: np.ndarray, views: Mapping[str, Detections], t: int, x: np.ndarray
    ) -> np.ndarray:
        """Pixels ``(C, M, K, 2)`` of views taken ``dt`` off the set's stamp, moved to it.

        A view at ``t + dt`` saw a keypoint at ``X + v dt`` (``X`` predicted at
        ``t``, ``v`` its filtered velocity), so its pixel is moved by
        ``P(X) - P(X + v dt)``: triangulated together, views of a free-running
        rig then agree on one instant. Keypoints without a prediction stay as
        they are; a synchronised rig (every ``dt`` below 0.5 ms) costs nothing.
        """
        dts = [
            (c, (views[name].stamp_ns - t) * 1e-9)
            for c, name in enumerate(self.rig.names)
            if name in views
        ]
        dts = [(c, dt) for c, dt in dts if abs(dt) >= MIN_SHUTTER_OFFSET_S]
        if not dts or not len(x):
            return pixels
        v = self._filters.v
        known = np.isfinite(x).all(axis=-1) & np.isfinite(v).all(axis=-1)
        out = pixels.copy()
        for c, dt in dts:
            cam = self.rig[c]
            shift = cam.project(x + v * dt) - cam.project(x)  # (M, K, 2)
            move = known[..., None] & np.isfinite(shift)
            out[c] = np.where(move, pixels[c] - shift, pixels[c])
        return out

    def _gather(self, assoc: Association, views: Mapping[str, Detections]):
        """Pixels ``(C, M, K, 2)``, confidences ``(C, M, K)`` and box sizes ``sqrt(w h)``
        ``(C, M)`` of the assigned detections.

        All views' detections are taken in one indexing of their concatenation
        (a row at the end stands for "no detection": NaN pixels, confidence 0).
        """
        names = self.rig.names
        present = [n for n in names if n in views]
        sizes = [len(views[n]) if n in views else 0 for n in names]
        offsets = np.cumsum([0, *sizes[:-1]])
        missing = sum(sizes)
        stacked = np.concatenate([*(views[n].keypoints for n in present), self._no_detection])
        boxes = np.concatenate([*(views[n].boxes for n in present), _NO_BOX])
        rows = np.where(assoc.det_index >= 0, assoc.det_index + offsets[:, None], missing)
        kp = stacked[rows]  # (C, M, K, 3)
        return kp[..., :2], kp[..., 2], box_size(boxes)[rows]


#: The box of "no detection" in :meth:`Fusion._gather`.
_NO_BOX = np.full((1, 4), np.nan)
_NO_BOX.flags.writeable = False


def _rows_of(ids: np.ndarray, source_ids: np.ndarray, values: np.ndarray) -> np.ndarray:
    """``values`` (rows of ascending ``source_ids``) in the rows of ``ids``; NaN for new ones."""
    out = np.full((len(ids), *values.shape[1:]), np.nan)
    if len(source_ids):
        pos = np.minimum(np.searchsorted(source_ids, ids), len(source_ids) - 1)
        hit = source_ids[pos] == ids
        out[hit] = values[pos[hit]]
    return out
