"""The whole pipeline offline: images or detections in, fused 3D poses out, no DDS.

It chains the same core stages the node graph runs (pose estimator, one
:class:`~muppet3d_ros.core.sort.CameraTracker` per camera,
:class:`~muppet3d_ros.core.sync.FrameSynchronizer`,
:class:`~muppet3d_ros.core.fusion.Fusion`), configured from the same YAML files,
and rounds detections to float32 between stages as the messages do, so an
offline run over a bag reproduces what the live graph publishes. The
synchroniser's clock is the newest stamp seen, which makes the run
deterministic and as fast as the machine allows.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Iterable, Iterator, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from ..core.calibration import load_calibration, rig_from_camera_infos
from ..core.camera import Rig
from ..core.config_docs import flat_fields
from ..core.detections import Detections
from ..core.fusion import Fusion, FusionConfig, FusionOutput
from ..core.images import ImageError, compressed_to_bgr, image_to_bgr
from ..core.keypoints import PIGEON, Skeleton
from ..core.paper import PaperFailure
from ..core.paper_sort import PaperCameraTracker
from ..core.sort import CameraTracker, SortConfig
from ..core.sync import synchronizer
from ..live.graph import share_dir

CALIBRATION_TOPIC = "/muppet3d/calibration"
#: The simulator's world frame (z up, floor at z = 0), as fusion algorithm settings:
#: what every tool running a simulated bag passes, rather than leaving it to be estimated.
SIMULATOR_WORLD: dict[str, Any] = {"world.up": [0.0, 0.0, 1.0], "world.floor_m": 0.0}


def _node_params(path: Path, node: str) -> dict[str, Any]:
    """The ``ros__parameters`` of ``node`` (or of the ``/**`` wildcard) in a parameters YAML."""
    with open(path, encoding="utf-8") as f:
        doc = yaml.safe_load(f) or {}
    for key in (node, f"/{node}", "/**"):
        if key in doc:
            return dict(doc[key].get("ros__parameters", {}))
    return {}


def as_transmitted(det: Detections) -> Detections:
    """``det`` with its numbers rounded to float32, as a Detection2DArray carries them."""

    def f32(a: np.ndarray) -> np.ndarray:
        return a.astype(np.float32).astype(np.float64)

    return replace(det, boxes=f32(det.boxes), scores=f32(det.scores), keypoints=f32(det.keypoints))


@dataclass
class PipelineConfig:
    """Where each stage takes its settings from (the nodes' YAML files by default)."""

    fusion_yaml: Path = field(default_factory=lambda: share_dir() / "config" / "fusion.yaml")
    tracker_yaml: Path = field(default_factory=lambda: share_dir() / "config" / "tracker.yaml")
    mode: str = ""  # identity mode override: reassociate | cluster_once | paper
    num_animals: int = 0  # animals in the recording (the paper mode needs it); 0: the YAML's
    skeleton: Skeleton = PIGEON  # keypoint layout of every stage
    # Dotted FusionConfig settings over the YAML's, e.g. SIMULATOR_WORLD.
    algorithm: dict[str, Any] = field(default_factory=dict)
    # Detections stamped before this are left out (the authors' later start of a sequence).
    start_ns: int = 0
    # Keep only every k-th capture of a bag, as a pose node shedding whole captures under
    # load hands them on: the deterministic stand-in for an overloaded live graph.
    every: int = 1

    def __post_init__(self) -> None:
        if self.every < 1:
            raise ValueError(f"every ({self.every}) must be >= 1: keep every k-th capture")

    def fusion(self) -> FusionConfig:
        config = FusionConfig.from_yaml(self.fusion_yaml)
        if self.algorithm:
            config = FusionConfig.from_dict({**flat_fields(config), **self.algorithm})
        if self.mode or self.num_animals:
            config.identity = replace(
                config.identity,
                mode=self.mode or config.identity.mode,
                num_animals=self.num_animals or config.identity.num_animals,
            )
        return config

    def sort(self) -> SortConfig:
        params = _node_params(self.tracker_yaml, "tracker_node")
        known = SortConfig.__dataclass_fields__
        return SortConfig(**{k: v for k, v in params.items() if k in known})

    def sync(self) -> dict[str, Any]:
        return dict(_node_params(self.fusion_yaml, "fusion_node").get("sync", {}))


@dataclass
class PipelineResult:
    """What an offline run produced."""

    outputs: list[FusionOutput]
    tracks: dict[str, list[Detections]]
    counters: dict[str, int]
    problems: list[str]
    interrupted: bool = False  # Ctrl-C: the frames before it were processed
    # Paper mode: where upstream's code would have raised, and the stamp of that frame set.
    paper_failure: PaperFailure | None = None
    paper_failure_ns: int | None = None


class Pipeline:
    """Per-camera tracking, synchronisation and fusion over a stream of detections."""

    def __init__(self, rig: Rig, cameras: Sequence[str], config: PipelineConfig | None = None):
        config = config or PipelineConfig()
        self.cameras = list(cameras)
        self.rig = rig.subset(self.cameras)
        fusion = config.fusion()
        if fusion.identity.mode == "paper":
            # Fed as upstream: the top N of the raw detections, through its SORT.
            n = fusion.identity.num_animals
            self.trackers = {
                c: PaperCameraTracker(n, config.sort(), config.skeleton) for c in self.cameras
            }
        else:
            self.trackers = {c: CameraTracker(config.sort(), config.skeleton) for c in self.cameras}
        self.start_ns = config.start_ns
        self.sync = synchronizer(self.cameras, config.sync())
        self.skeleton = config.skeleton
        self.fusion = Fusion(self.rig, fusion, skeleton=config.skeleton)
        self.result = PipelineResult([], {c: [] for c in self.cameras}, {}, [])
        self._clock_ns = 0

    def _count(self, key: str) -> None:
        self.result.counters[key] = self.result.counters.get(key, 0) + 1

    def push(self, det: Detections) -> list[FusionOutput]:
        """Track one camera's detections and fuse every frame set that completes."""
        if det.camera not in self.trackers:
            self._count("dropped/unknown_camera")
            self.result.problems.append(f"detections of unknown camera {det.camera!r} skipped")
            return []
        if det.stamp_ns < self.start_ns:
            self._count(f"skipped/{det.camera}/before_start")
            return []
        step = self.trackers[det.camera].step(as_transmitted(det))
        for rejection in step.rejected:
            self._count(f"rejected/{det.camera}")
            self.result.problems.append(str(rejection))
        if step.tracks is None:
            self._count(f"dropped/{det.camera}/duplicate")
            return []
        tracks = as_transmitted(step.tracks)
        self.result.tracks[det.camera].append(tracks)
        self._clock_ns = max(self._clock_ns, tracks.stamp_ns)
        return self._fuse(self.sync.push(tracks, self._clock_ns))

    def finish(self) -> list[FusionOutput]:
        """Fuse what is still buffered, as if the deadline had passed."""
        return self._fuse(self.sync.poll(self._clock_ns + 10**12))

    def _fuse(self, frame_sets: Iterable) -> list[FusionOutput]:
        outs = [self.fusion.step(fs) for fs in frame_sets]
        self.result.outputs += outs
        for out in outs:
            self.result.problems += out.problems
            failure = self.fusion.identity.paper_failure
            if failure is not None and self.result.paper_failure is None:
                self.result.paper_failure, self.result.paper_failure_ns = failure, out.stamp_ns
        return outs


def image_topics(cameras: Sequence[str], compressed: bool) -> dict[str, str]:
    """Topic -> camera for the image streams of ``cameras``."""
    suffix = "image_raw/compressed" if compressed else "image_raw"
    return {f"/{c}/{suffix}": c for c in cameras}


def bag_rig(bag: Path, calibration: Path | None = None) -> Rig:
    """The rig from a calibration file, else from the bag's latched calibration topic."""
    if calibration:
        return load_calibration(calibration)
    from ..bag.reader import BagReader

    with BagReader(bag) as reader:
        for message in reader.messages(topics=[CALIBRATION_TOPIC]):
            msg = reader.decode(message)
            return rig_from_camera_infos(msg.cameras, world_frame=msg.header.frame_id or "world")
    raise ValueError(
        f"bag {bag} has no {CALIBRATION_TOPIC} topic; pass the calibration file explicitly"
    )


def bag_keypoint_names(bag: Path) -> tuple[str, ...] | None:
    """The keypoint names the first detections message of ``bag`` declares, if any."""
    from ..bag.reader import BagReader

    with BagReader(bag) as reader:
        topics = [t for t in reader.topics if t.endswith("/detections")]
        for message in reader.messages(topics=topics) if topics else ():
            return tuple(reader.decode(message).keypoint_names)
    return None


def _frames(reader: Any, topics: dict[str, str]) -> Iterator[list[tuple[str, Any]]]:
    """Messages of ``topics`` grouped by log time (the images of one capture instant)."""
    group: list[tuple[str, Any]] = []
    group_ns: int | None = None
    for message in reader.messages(topics=list(topics)):
        if group and message.stamp_ns != group_ns:
            yield group
            group = []
        group_ns = message.stamp_ns
        group.append((topics[message.topic], reader.decode(message)))
    if group:
        yield group


def _meta(msg: Any, camera: str) -> dict[str, Any]:
    stamp = msg.header.stamp
    return {
        "stamp_ns": int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec),
        "camera": camera,
        "frame_id": msg.header.frame_id,
    }


def run_on_bag(
    bag: Path,
    source: str = "images",
    cameras: Sequence[str] | None = None,
    calibration: Path | None = None,
    config: PipelineConfig | None = None,
    estimator: Any = None,
    compressed: bool = True,
    progress: Callable[[int, int], None] | None = None,
) -> PipelineResult:
    """Run the pipeline over a bag's images (``source='images'``) or ``detections`` topics.

    ``estimator`` (a :class:`~muppet3d_ros.models.base.PoseEstimator`) is needed
    for images; the views of one instant go through it as one batch, as the
    batching pose node does. ``progress(done, total)`` is called per instant.
    Keypoints are taken by the names they carry into ``config.skeleton``'s order;
    names that are not its keypoints are a ``ValueError`` naming the topic.
    With ``config.every`` k > 1 only captures 0, k, 2k, ... of the bag are processed.
    """
    from ..bag.reader import BagReader
    from ..messages import KEYPOINT_NAMES_MISMATCH, detections_from_msg, in_skeleton_order

    rig = bag_rig(bag, calibration)
    cameras = list(cameras or rig.names)
    pipeline_config = config or PipelineConfig()
    pipeline = Pipeline(rig, cameras, pipeline_config)
    skeleton = pipeline.skeleton

    def keep(det: Detections, problems: Sequence[Any], topic: str) -> Detections:
        for problem in problems:
            if problem.reason == KEYPOINT_NAMES_MISMATCH:
                raise ValueError(
                    f"bag {bag}, {topic}: {problem}. Pass the skeleton the detections were "
                    "made with (muppet3d eval --skeleton NAME_OR_FILE)"
                )
            pipeline.result.problems.append(str(problem))
        return det

    if source == "images":
        if estimator is None:
            raise ValueError("source='images' needs a pose estimator")
        topics = image_topics(cameras, compressed)
    elif source == "detections":
        topics = {f"/{c}/detections": c for c in cameras}
    else:
        raise ValueError(f"source must be 'images' or 'detections', got {source!r}")

    try:
        with BagReader(bag) as reader:
            present = set(reader.select(topics=list(topics)))
            if not present:
                raise ValueError(f"bag {bag} has none of the topics {sorted(topics)}")
            total = max(reader.topics[t].message_count for t in present)
            for done, group in enumerate(_frames(reader, topics), start=1):
                if (done - 1) % pipeline_config.every:
                    continue
                if source == "images":
                    views, images = [], []
                    for cam, msg in group:
                        try:
                            images.append(
                                compressed_to_bgr(msg) if compressed else image_to_bgr(msg)
                            )
                            views.append((cam, msg))
                        except ImageError as exc:
                            pipeline._count(f"dropped/{cam}/image_{exc.reason}")
                            pipeline.result.problems.append(f"{cam}: {exc}")
                    for (cam, msg), det in zip(views, estimator.predict(images), strict=True):
                        meta = _meta(msg, cam)
                        det.stamp_ns, det.camera, det.frame_id = (
                            meta["stamp_ns"],
                            cam,
                            meta["frame_id"],
                        )
                        det, mismatch = in_skeleton_order(det, skeleton)
                        pipeline.push(keep(det, [mismatch] if mismatch else [], "pose model"))
                else:
                    for cam, msg in group:
                        det, problems = detections_from_msg(msg, skeleton)
                        det = keep(det, problems, f"/{cam}/detections")
                        det.camera = cam
                        pipeline.push(det)
                if progress:
                    progress(done, total)
    except KeyboardInterrupt:
        # Keep what was processed: the caller writes and scores it.
        pipeline.result.interrupted = True
        print("interrupted: finishing with the frames processed so far", file=sys.stderr)
    pipeline.finish()
    return pipeline.result
