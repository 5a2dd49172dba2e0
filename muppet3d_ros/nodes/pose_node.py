"""Pose node: camera images in, 2D detections (boxes, scores, 9 keypoints) out, header copied.

One node per camera namespace::

    pose_node --ros-args -r __ns:=/cam0 --params-file config/pose.yaml

or one node serving several cameras, batching them through one forward pass::

    pose_node --ros-args -p "cameras:=[cam0, cam1, cam2, cam3]"

Topics: ``image_raw/compressed`` (``sensor_msgs/CompressedImage``, when
``compressed``) or ``image_raw`` (``sensor_msgs/Image``) in; ``detections``
(``muppet3d_msgs/Detection2DArray``) out, relative to the namespace, or
``/<cam>/...`` for each entry of ``cameras``.

Only the latest frame of a camera is processed: subscriptions keep one message,
and a frame that a newer one replaces before inference reaches it is dropped
and counted (``dropped/stale``), so latency never grows with a queue.
"""

from __future__ import annotations

import threading
import time

import torch
from muppet3d_msgs.msg import Detection2DArray
from rcl_interfaces.msg import ParameterDescriptor
from rclpy.node import Node
from sensor_msgs.msg import CompressedImage, Image

from ..core.images import ImageError, compressed_to_bgr, image_to_bgr
from ..models.base import KINDS, WeightsError, load_estimator
from .common import Diagnostics, StartupError, qos_from_params, run, stamp_to_ns, subscribe
from .convert import detections_to_msg

LOG_THROTTLE_S = 5.0


class PoseNode(Node):
    """Thin adapter around a :class:`~muppet3d_ros.models.base.PoseEstimator`."""

    def __init__(self) -> None:
        super().__init__("pose_node")
        ro = ParameterDescriptor(read_only=True)
        p = {
            name: self.declare_parameter(name, default, ro).value
            for name, default in (
                ("model", "fast"),
                ("weights", ""),
                ("device", "auto"),
                ("score_threshold", 0.3),
                ("max_animals", 10),
                ("compressed", True),
                ("batch_wait_s", 0.02),
                ("threads", 1),
            )
        }
        cameras = self.declare_parameter(
            "cameras",
            [""],
            ParameterDescriptor(
                read_only=True, description="camera namespaces to serve; [''] = this node's own"
            ),
        ).value
        if p["threads"] > 0:
            # Measured on a shared 2-core machine: 1 thread 85 images/s, 2 threads 27
            # (extra threads spin when the cores are busy); 0 keeps torch's default.
            torch.set_num_threads(int(p["threads"]))
        if p["model"] not in KINDS:
            raise StartupError(
                f"parameter model={p['model']!r} is not one of {list(KINDS)}; e.g. -p model:=fast"
            )
        try:
            self.estimator = load_estimator(
                p["model"],
                p["weights"] or None,
                device=p["device"],
                score_threshold=p["score_threshold"],
                max_animals=p["max_animals"],
            )
        except (WeightsError, RuntimeError, ValueError) as exc:
            raise StartupError(f"pose model {p['model']!r}: {exc}") from exc
        self.batch_wait_s = float(p["batch_wait_s"])
        self.diagnostics = Diagnostics(self)
        in_qos = qos_from_params(self, "input", "sensor_data", depth=1)
        out_qos = qos_from_params(self, "output", "reliable", depth=10)
        msg_type = CompressedImage if p["compressed"] else Image
        self._decode = compressed_to_bgr if p["compressed"] else image_to_bgr
        suffix = "image_raw/compressed" if p["compressed"] else "image_raw"
        own = [c for c in cameras if c] or [""]
        self._pending: dict[str, object] = {}
        self._lock = threading.Condition()
        self._outputs = {}
        self._inputs = []
        for cam in own:
            prefix = f"/{cam.strip('/')}/" if cam else ""
            name = cam.strip("/") or self.get_namespace().strip("/").split("/")[-1]
            self._outputs[name] = self.create_publisher(
                Detection2DArray, f"{prefix}detections", out_qos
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
        self._stop = threading.Event()
        self._worker = threading.Thread(target=self._serve, name="pose_inference", daemon=True)
        self._worker.start()
        est = self.estimator
        self.get_logger().info(
            f"pose model {p['model']} on {est.device} (score_threshold={est.score_threshold}, "
            f"max_animals={est.max_animals}); "
            + ", ".join(
                f"{s.topic_name} -> {pub.topic_name}"
                for s, pub in zip(self._inputs, self._outputs.values(), strict=True)
            )
        )

    def _on_image(self, camera: str, msg: object) -> None:
        with self._lock:
            if camera in self._pending:
                self.diagnostics.count("dropped/stale")
            self._pending[camera] = msg
            self._lock.notify()
        self.diagnostics.tick("images")

    def _take_batch(self) -> dict[str, object]:
        """Wait for frames; give the other cameras up to ``batch_wait_s`` to join the batch."""
        with self._lock:
            while not self._pending and not self._stop.is_set():
                self._lock.wait(0.1)
            deadline = time.monotonic() + self.batch_wait_s
            while len(self._pending) < len(self._outputs) and not self._stop.is_set():
                left = deadline - time.monotonic()
                if left <= 0:
                    break
                self._lock.wait(left)
            batch, self._pending = self._pending, {}
        return batch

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
        for cam, header, det in zip(cams, headers, results, strict=True):
            det.camera = cam
            det.frame_id = header.frame_id
            det.stamp_ns = stamp_to_ns(header.stamp)
            self._outputs[cam].publish(detections_to_msg(det, header))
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
