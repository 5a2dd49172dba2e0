"""One filled-in sample of every muppet3d_ros type, shared by a test and its publisher process.

Run as a script it publishes every sample on ``/samples/<Type>`` until SIGINT.
"""

from __future__ import annotations

import math
import sys

from geometry_msgs.msg import Point
from std_msgs.msg import Header

from muppet3d_ros import msg as m
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES


def _header(frame: str) -> Header:
    h = Header(frame_id=frame)
    h.stamp.sec, h.stamp.nanosec = 1_700_000_123, 456_789_000
    return h


def samples() -> dict[str, object]:
    """Type name -> a message using every field, NaN where a field may be missing."""
    kp = [m.Keypoint2D(x=10.5 + i, y=20.25 + i, confidence=0.5) for i in range(9)]
    kp[3] = m.Keypoint2D(x=math.nan, y=math.nan, confidence=0.0)
    det = m.Detection2D(
        x1=1.0, y1=2.0, x2=30.5, y2=40.5, score=0.75, keypoints=kp, track_id=7, track_confirmed=True
    )
    dets = m.Detection2DArray(
        header=_header("cam1_optical_frame"),
        camera_name="cam1",
        image_width=640,
        image_height=360,
        keypoint_names=list(KEYPOINT_NAMES),
        detections=[det, m.Detection2D(keypoints=kp, track_id=m.Detection2D.TRACK_ID_NONE)],
    )
    animal = m.AnimalPose3D(
        id=3,
        state=m.AnimalPose3D.STATE_COASTING,
        keypoints=[Point(x=0.5 * i, y=-0.25, z=0.125) for i in range(8)]
        + [Point(x=math.nan, y=math.nan, z=math.nan)],
        confidence=[0.5] * 8 + [0.0],
        num_views=[4] * 8 + [0],
        reprojection_error=1.5,
    )
    poses = m.AnimalPose3DArray(
        header=_header("world"),
        keypoint_names=list(KEYPOINT_NAMES),
        cameras=["cam0", "cam1"],
        animals=[animal],
    )
    binding = m.IdentityBinding(
        global_id=3, track_ids=[12, -1], costs=[2.5, math.nan], confidence=0.875
    )
    table = m.IdentityTable(
        header=_header("world"),
        camera_names=["cam0", "cam1"],
        identities=[binding],
        events=["bound cam0:12 to id 3"],
    )
    cam = m.CameraCalibration(
        name="cam0",
        frame_id="cam0_optical_frame",
        width=640,
        height=360,
        k=[500.0, 0.0, 320.0, 0.0, 500.0, 180.0, 0.0, 0.0, 1.0],
        d=[-0.1, 0.01, 0.0, 0.0, 0.0],
        r=[1.0, 0.0, 0.0, 0.0, 0.0, -1.0, 0.0, 1.0, 0.0],
        t=[0.0, 1.0, 2.5],
    )
    rig = m.RigCalibration(header=_header("world"), cameras=[cam])
    return {
        "Keypoint2D": kp[0],
        "Detection2D": det,
        "Detection2DArray": dets,
        "AnimalPose3D": animal,
        "AnimalPose3DArray": poses,
        "IdentityBinding": binding,
        "IdentityTable": table,
        "CameraCalibration": cam,
        "RigCalibration": rig,
    }


def main() -> int:
    import rclpy
    from rclpy.executors import ExternalShutdownException

    rclpy.init(args=sys.argv)
    node = rclpy.create_node("sample_publisher")
    items = samples()
    pubs = {
        name: node.create_publisher(type(msg), f"/samples/{name}", 10)
        for name, msg in items.items()
    }

    def publish() -> None:
        for name, msg in items.items():
            pubs[name].publish(msg)

    node.create_timer(0.1, publish)
    try:
        rclpy.spin(node)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    node.destroy_node()
    rclpy.try_shutdown()
    return 0


if __name__ == "__main__":
    sys.exit(main())
