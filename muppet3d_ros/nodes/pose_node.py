"""Pose node: camera images in, 2D detections (boxes, scores, keypoints) out, header copied.

One node per camera namespace::

    pose_node --ros-args -r __ns:=/cam0 --params-file config/pose.yaml

or one node serving several cameras, batching them through one forward pass::

    pose_node --ros-args -p "cameras:=[cam0, cam1, cam2, cam3]"

Topics: ``image_raw/compressed`` (``sensor_msgs/CompressedImage``, when
``compressed``) or ``image_raw`` (``sensor_msgs/Image``) in; ``detections``
(``muppet3d_ros/Detection2DArray``) out, relative to the namespace, or
``/<cam>/...`` for each entry of ``cameras``.

Frames are grouped by capture (:class:`~muppet3d_ros.core.frame_queue.FrameSetQueue`):
one batch is one instant on every served camera. When the model falls behind,
whole captures are shed, never single cameras' frames, so every processed set
is complete and the latency stays bounded; each shed capture is counted
(``shed/frame_sets``) and announced on parameter ``shed_topic`` (default
``/muppet3d/frames_shed``, absolute so that pose nodes in camera namespaces
reach the one fusion node; ``std_msgs/Header``, the capture's stamp), so
downstream can tell a capture that was never processed from an animal that was
not seen.

The ``skeleton`` parameter (a shipped skeleton's name or a skeleton YAML path,
default ``pigeon``) names the keypoints the detections carry, in its order; the
model's keypoints must be the same set (checked at start-up).
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from typing import Any

import torch
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image
from std_msgs.msg import Header

from muppet3d_ros.msg import Detection2DArray

from ..core.detections import Detections
from ..core.frame_queue import CaptureSet, FrameSetQueue
from ..core.images import ImageError, compressed_to_bgr, image_to_bgr
from ..messages import in_skeleton_order, stamp_to_ns
from ..models.base import WeightsError
from ..models.factory import KINDS, load_estimator
from .diagnostics import Diagnostics
from .lifecycle import StartupError, run
from .local_link import deliver
from .params import declare_fixed, served_cameras, skeleton_param
from .qos import QOS_OVERRIDES, qos_from_params
from .topics import FRAMES_SHED_TOPIC, subscribe

LOG_THROTTLE_S = 5.0
#: Where shed captures are announced: the fusion node's topic, whatever the pose node's namespace.


# (name, default, description) of the pose node's parameters, all fixed at start-up.
PARAMETERS: tuple[tuple[str, Any, str], ...] = (
    ("model", "fast", f"pose model: one of {list(KINDS)}"),
    ("weights", "", "weights file or ONNX model card; empty: the shipped weights"),
    ("backend", "torch", "inference backend of the fast model: torch or onnxruntime"),
    ("device", "auto", "auto, cpu or cuda[:N]"),
    ("score_threshold", 0.3, "detections scoring less are dropped"),
    ("max_animals", 10, "most detections kept per image, best first"),
    ("flip_test", False, "average with the mirrored image's keypoints (twice the cost)"),
    ("compressed", True, "subscribe to image_raw/compressed (JPEG) instead of image_raw"),
    ("batch_wait_s", 0.02, "longest wait (s) for a capture's other cameras before a batch"),
    ("frame_set_slop_s", 0.015, "capture-time difference (s) within one batch until learned"),
    ("max_waiting_sets", 1, "ready captures waiting for a busy model; the oldest is shed whole"),
    ("threads", 1, "torch/ONNX Runtime intra-op threads; 0: the library's default"),
    ("shed_topic", FRAMES_SHED_TOPIC, "where the stamps of shed captures are published"),
)


class PoseNode(Node):
    """Thin adapter around a :class:`~muppet3d_ros.models.base.PoseEstimator`."""

    def __init__(self, **node_options: Any) -> None:
        # node_options (namespace, cli_args, ...) place the node in a shared process.
        super().__init__("pose_node", **node_options)
        p = declare_fixed(self, PARAMETERS)
        own = served_cameras(self)
        if p["threads"] > 0:
            # Measured on a shared 2-core machine: 1 thread 85 images/s, 2 threads 27
            # (extra threads spin when the cores are busy); 0 keeps torch's default.
            torch.set_num_threads(int(p["threads"]))
        self.skeleton = skeleton_param(self)
        self.estimator = self._load_model(p)
        self.diagnostics = Diagnostics(self)
        self._create_topics(own, p)
        try:
            self._queue = FrameSetQueue(
                list(self._outputs),
                slop_ns=int(float(p["frame_set_slop_s"]) * 1e9),
                wait_ns=int(float(p["batch_wait_s"]) * 1e9),
                max_waiting=int(p["max_waiting_sets"]),
            )
        except ValueError as exc:
            raise StartupError(f"pose_node parameters: {exc}") from exc
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._serve, name="pose_inference", daemon=True)
        self._worker.start()
        est = self.estimator
        self.get_logger().info(
            f"pose model {p['model']} ({p['backend']}) on {est.device} "
            f"(score_threshold={est.score_threshold}, max_animals={est.max_animals}, "
            f"flip_test={est.flip_test}); "
            + ", ".join(
                f"{s.topic_name} -> {pub.topic_name}"
                for s, pub in zip(self._inputs, self._outputs.values(), strict=True)
            )
        )

    def _load_model(self, p: dict[str, Any]) -> Any:
        if p["model"] not in KINDS:
            raise StartupError(
                f"parameter model={p['model']!r} is not one of {list(KINDS)}; e.g. -p model:=fast"
            )
        try:
            # The model's detections come in the skeleton's order; weights trained
            # for other keypoints are refused here, naming the file.
            return load_estimator(
                p["model"],
                p["weights"] or None,
                backend=p["backend"],
                threads=p["threads"],
                device=p["device"],
                score_threshold=p["score_threshold"],
                max_animals=p["max_animals"],
                flip_test=p["flip_test"],
                skeleton=self.skeleton,
            )
        except (WeightsError, RuntimeError, ValueError) as exc:
            raise StartupError(
                f"pose model {p['model']!r} (weights {p['weights'] or 'shipped'!r}, skeleton "
                f"{self.skeleton.name!r}): {exc}"
            ) from exc

    def _create_topics(self, own: list[str], p: dict[str, Any]) -> None:
        """Per served camera, its image subscription and detections publisher."""
        # Deep enough that frames of one capture (one per camera) are never
        # overwritten before the callback sees them; the queue below sheds.
        in_qos = qos_from_params(self, "input", "sensor_data", depth=4)
        out_qos = qos_from_params(self, "output", "reliable", depth=10)
        msg_type = CompressedImage if p["compressed"] else Image
        self._decode = compressed_to_bgr if p["compressed"] else image_to_bgr
        suffix = "image_raw/compressed" if p["compressed"] else "image_raw"
        self._lock = threading.Condition()
        self._outputs = {}
        self._inputs = []
        self._sinks: dict[str, Callable[[Detections, Header], None]] = {}
        self._shed_pub = self.create_publisher(Header, p["shed_topic"], out_qos)
        self._shed_sink: Callable[[Header], None] | None = None
        for cam in own:
            prefix = f"/{cam.strip('/')}/" if cam else ""
            name = cam.strip("/") or self.get_namespace().strip("/").split("/")[-1]
            self._outputs[name] = self.create_publisher(
                Detection2DArray,
                f"{prefix}detections",
                out_qos,
                qos_overriding_options=QOS_OVERRIDES,
            )
            self._inputs.append(
                subscribe(
                    self,
                    msg_type,
                    f"{prefix}{suffix}",
                    lambda m, n=name: self._on_image(n, m),
                    in_qos,
                    "Set input_reliability to match the camera (best_effort accepts both).",
                    self.diagnostics,
                )
            )

    def hand_over(self, camera: str, sink: Callable[[Detections, Header], None]) -> None:
        """Give ``camera``'s detections to ``sink`` in this process instead of serialising them.

        They are still published on DDS while anything else subscribes.
        """
        self._sinks[camera] = sink

    def hand_over_shed(self, sink: Callable[[Header], None]) -> None:
        """Give the announcements of shed frame sets to ``sink`` in this process as well."""
        self._shed_sink = sink

    def _on_image(self, camera: str, msg: object) -> None:
        now = time.monotonic_ns()
        with self._lock:
            late = self._queue.late
            shed = self._queue.add(camera, stamp_to_ns(msg.header.stamp), msg, now)
            if self._queue.late != late:
                self.diagnostics.count("dropped/late_frame")
            self._lock.notify()
        for capture in shed:
            self._announce_shed(capture)
        self.diagnostics.tick("images")

    def _announce_shed(self, capture: CaptureSet) -> None:
        self.diagnostics.count("shed/frame_sets")
        self.diagnostics.count("shed/frames", len(capture.items))
        header = Header(frame_id=",".join(sorted(capture.items)))
        header.stamp = next(iter(capture.items.values())).header.stamp
        if self._shed_pub.get_subscription_count():
            self._shed_pub.publish(header)
        if self._shed_sink is not None:
            self._shed_sink(header)

    def _take_batch(self) -> dict[str, object]:
        """Wait for the next ready capture set (see :class:`FrameSetQueue`)."""
        with self._lock:
            while not self._stop.is_set():
                capture = self._queue.take(time.monotonic_ns())
                if capture is not None:
                    return capture.items
                deadline = self._queue.next_deadline_ns()
                left = 0.1 if deadline is None else (deadline - time.monotonic_ns()) * 1e-9
                self._lock.wait(min(max(left, 0.0), 0.1))
        return {}

    def _serve(self) -> None:
        while not self._stop.is_set():
            batch = self._take_batch()
            if batch:
                self._process(batch)

    def _process(self, batch: dict[str, object]) -> None:
        diag = self.diagnostics
        cams, images, headers = [], [], []
        for cam, msg in batch.items():
            try:
                images.append(self._decode(msg))
            except ImageError as exc:
                diag.count(f"rejected/{exc.reason}")
                self.get_logger().error(
                    f"camera {cam!r} stamp {stamp_to_ns(msg.header.stamp)}: {exc}; frame skipped",
                    throttle_duration_sec=LOG_THROTTLE_S,
                )
                continue
            cams.append(cam)
            headers.append(msg.header)
        if not images:
            return
        start = time.perf_counter()
        try:
            results = self.estimator.predict(images)
        except Exception as exc:  # a frame must never take the node down
            diag.count("rejected/inference", len(images))
            self.get_logger().error(
                f"inference failed on {len(images)} image(s) of {cams}: {exc!r}",
                throttle_duration_sec=LOG_THROTTLE_S,
            )
            return
        diag.latency("inference", time.perf_counter() - start)
        diag.count("batches")
        for cam, header, found in zip(cams, headers, results, strict=True):
            found.camera = cam
            found.frame_id = header.frame_id
            found.stamp_ns = stamp_to_ns(header.stamp)
            det, mismatch = in_skeleton_order(found, self.skeleton)
            if mismatch is not None:
                diag.count(f"rejected/{mismatch.reason}", mismatch.detections)
                self.get_logger().error(str(mismatch), throttle_duration_sec=LOG_THROTTLE_S)
            deliver(self._outputs[cam], det, header, self._sinks.get(cam))
            diag.count("detections", len(det))
        diag.count("frames_published", len(results))

    def close(self) -> None:
        """Stop the inference thread (called by :func:`~.common.run` before shutdown)."""
        self._stop.set()
        with self._lock:
            self._lock.notify_all()
        self._worker.join(timeout=5.0)


def main(args: list[str] | None = None) -> int:
    """Console-script entry point."""
    return run(PoseNode, args)
