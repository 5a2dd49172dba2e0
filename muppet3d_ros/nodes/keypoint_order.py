"""What a node does with detections whose keypoint names are not its skeleton's.

A publisher running another model (or a node given another ``skeleton``)
sends keypoints the node cannot place: the whole message is rejected, never
guessed at. Each such message is counted (``rejected/keypoint_names``, in
detections), logged (throttled) and shown as an ERROR diagnostics status
``keypoints`` naming the camera, until that camera sends names that fit again.
"""

from __future__ import annotations

from collections.abc import Sequence

from diagnostic_msgs.msg import DiagnosticStatus
from rclpy.node import Node

from ..core.keypoints import Skeleton
from ..messages import KEYPOINT_NAMES_MISMATCH, Rejection
from .diagnostics import Diagnostics

LOG_THROTTLE_S = 5.0


class KeypointOrderCheck:
    """Counts, logs and reports the keypoint-name mismatches of every camera a node serves."""

    def __init__(self, node: Node, diagnostics: Diagnostics, skeleton: Skeleton) -> None:
        self._node = node
        self._diagnostics = diagnostics
        self._skeleton = skeleton
        self._bad: dict[str, str] = {}
        self._publish()

    def check(self, camera: str, rejections: Sequence[Rejection]) -> list[Rejection]:
        """Handle ``camera``'s mismatches among ``rejections``; returns the other rejections."""
        mismatched = [r for r in rejections if r.reason == KEYPOINT_NAMES_MISMATCH]
        if mismatched:
            for r in mismatched:
                self._diagnostics.count(f"rejected/{KEYPOINT_NAMES_MISMATCH}", r.detections)
                self._node.get_logger().error(r.text, throttle_duration_sec=LOG_THROTTLE_S)
            self._bad[camera] = mismatched[-1].text
            self._publish()
        elif self._bad.pop(camera, None) is not None:
            self._publish()
        return [r for r in rejections if r.reason != KEYPOINT_NAMES_MISMATCH]

    def _publish(self) -> None:
        s = self._skeleton
        if self._bad:
            cams = sorted(self._bad)
            self._diagnostics.task(
                "keypoints",
                DiagnosticStatus.ERROR,
                f"detections of {cams} rejected: their keypoint_names are not skeleton "
                f"{s.name!r}'s; latest: {self._bad[cams[-1]]}",
            )
        else:
            self._diagnostics.task(
                "keypoints",
                DiagnosticStatus.OK,
                f"skeleton {s.name!r}, {s.num_keypoints} keypoints",
            )
