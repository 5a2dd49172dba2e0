"""rosbags message objects of the project's bags, built from core objects (no ROS install).

:class:`MessageBuilder` turns a :class:`~muppet3d_ros.core.camera.Rig`, a camera
image or :class:`~muppet3d_ros.core.detections.Detections` into the messages
the simulator's and the importer's bags carry, so both write the same topics
the same way: ``muppet3d_ros/RigCalibration``, ``tf2_msgs/TFMessage`` (world ->
every optical frame), ``sensor_msgs/CameraInfo``, ``sensor_msgs/CompressedImage``
(JPEG), ``sensor_msgs/Image`` (bgr8), ``muppet3d_ros/Detection2DArray`` and
``muppet3d_ros/AnimalPose3DArray``.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np
from rosbags.typesys.store import Typestore
from scipy.spatial.transform import Rotation

from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.core.camera import Camera, Rig
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import Skeleton
from muppet3d_ros.messages import AnimalPoses, PoseTypes, animal_pose_msgs, ns_to_stamp

CALIBRATION_TOPIC = "/muppet3d/calibration"
TF_STATIC_TOPIC = "/tf_static"
JPEG_QUALITY = 85


def image_topic(cam: str, raw: bool) -> str:
    """The image topic of camera ``cam``: raw ``image_raw`` or JPEG ``image_raw/compressed``."""
    return f"/{cam}/image_raw" if raw else f"/{cam}/image_raw/compressed"


def detections_topic(cam: str) -> str:
    return f"/{cam}/detections"


def camera_info_topic(cam: str) -> str:
    return f"/{cam}/camera_info"


def _trimmed(dist: np.ndarray) -> np.ndarray:
    """Distortion as CameraInfo and CameraCalibration carry it: 5 coefficients unless 8 are used."""
    return dist.copy() if np.any(dist[5:]) else dist[:5].copy()


class MessageBuilder:
    """Builds rosbags message objects of the project's typestore."""

    def __init__(self, jpeg_quality: int = JPEG_QUALITY, typestore: Typestore | None = None):
        self.jpeg_quality = jpeg_quality
        self.ts = typestore if typestore is not None else make_typestore()
        self.T = self.ts.types
        self.pose_types = PoseTypes(
            *(
                self.T[f"{package}/msg/{name}"]
                for package, name in (
                    ("muppet3d_ros", "AnimalPose3D"),
                    ("geometry_msgs", "Point"),
                    ("geometry_msgs", "Vector3"),
                    ("geometry_msgs", "Pose"),
                    ("geometry_msgs", "Quaternion"),
                )
            )
        )

    def header(self, stamp_ns: int, frame_id: str) -> Any:
        stamp = ns_to_stamp(stamp_ns, self.T["builtin_interfaces/msg/Time"])
        return self.T["std_msgs/msg/Header"](stamp=stamp, frame_id=frame_id)

    def jpeg(self, stamp_ns: int, cam: Camera, data: bytes | np.ndarray) -> Any:
        """A CompressedImage of JPEG bytes that are already encoded (passed on unchanged)."""
        return self.T["sensor_msgs/msg/CompressedImage"](
            header=self.header(stamp_ns, cam.frame_id),
            format="jpeg",
            data=np.frombuffer(data, dtype=np.uint8) if isinstance(data, bytes) else data,
        )

    def compressed(self, stamp_ns: int, cam: Camera, image: np.ndarray) -> Any:
        """A CompressedImage of a BGR image, JPEG-encoded at :attr:`jpeg_quality`."""
        ok, jpeg = cv2.imencode(".jpg", image, [cv2.IMWRITE_JPEG_QUALITY, self.jpeg_quality])
        if not ok:
            raise RuntimeError(f"JPEG encoding failed for {cam.name}")
        return self.jpeg(stamp_ns, cam, jpeg.ravel())

    def raw(self, stamp_ns: int, cam: Camera, image: np.ndarray) -> Any:
        h, w = image.shape[:2]
        return self.T["sensor_msgs/msg/Image"](
            header=self.header(stamp_ns, cam.frame_id),
            height=h,
            width=w,
            encoding="bgr8",
            is_bigendian=0,
            step=3 * w,
            data=np.ascontiguousarray(image).ravel(),
        )

    def camera_info(self, stamp_ns: int, cam: Camera) -> Any:
        P = np.hstack([cam.K, np.zeros((3, 1))])
        roi = self.T["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        )
        dist = _trimmed(cam.dist)
        return self.T["sensor_msgs/msg/CameraInfo"](
            header=self.header(stamp_ns, cam.frame_id),
            height=cam.height,
            width=cam.width,
            distortion_model="rational_polynomial" if len(dist) == 8 else "plumb_bob",
            d=dist,
            k=cam.K.ravel().copy(),
            r=np.eye(3).ravel(),
            p=P.ravel(),
            binning_x=0,
            binning_y=0,
            roi=roi,
        )

    def rig_calibration(self, stamp_ns: int, rig: Rig) -> Any:
        cams = [
            self.T["muppet3d_ros/msg/CameraCalibration"](
                name=c.name,
                frame_id=c.frame_id,
                width=c.width,
                height=c.height,
                k=c.K.ravel().copy(),
                d=_trimmed(c.dist),
                r=c.R.ravel().copy(),
                t=c.t.copy(),
            )
            for c in rig
        ]
        return self.T["muppet3d_ros/msg/RigCalibration"](
            header=self.header(stamp_ns, rig.world_frame), cameras=cams
        )

    def tf_static(self, stamp_ns: int, rig: Rig) -> Any:
        transforms = []
        for c in rig:
            # Pose of the optical frame in the world: rotation camera -> world.
            x, y, z, w = Rotation.from_matrix(c.R.T).as_quat()
            tx, ty, tz = c.center
            transforms.append(
                self.T["geometry_msgs/msg/TransformStamped"](
                    header=self.header(stamp_ns, rig.world_frame),
                    child_frame_id=c.frame_id,
                    transform=self.T["geometry_msgs/msg/Transform"](
                        translation=self.T["geometry_msgs/msg/Vector3"](x=tx, y=ty, z=tz),
                        rotation=self.T["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
                    ),
                )
            )
        return self.T["tf2_msgs/msg/TFMessage"](transforms=transforms)

    def detections(self, det: Detections) -> Any:
        kp_t, d_t = self.T["muppet3d_ros/msg/Keypoint2D"], self.T["muppet3d_ros/msg/Detection2D"]
        items = [
            d_t(
                x1=float(b[0]),
                y1=float(b[1]),
                x2=float(b[2]),
                y2=float(b[3]),
                score=float(s),
                keypoints=[kp_t(x=float(x), y=float(y), confidence=float(c)) for x, y, c in k],
                track_id=int(i),
                track_confirmed=bool(ok),
            )
            for b, s, k, i, ok in zip(
                det.boxes, det.scores, det.keypoints, det.track_ids, det.confirmed, strict=True
            )
        ]
        return self.T["muppet3d_ros/msg/Detection2DArray"](
            header=self.header(det.stamp_ns, det.frame_id),
            camera_name=det.camera,
            image_width=det.image_size[0],
            image_height=det.image_size[1],
            keypoint_names=list(det.keypoint_names),
            detections=items,
        )

    def poses(
        self,
        stamp_ns: int,
        frame_id: str,
        cameras: list[str],
        poses: AnimalPoses,
        skeleton: Skeleton,
        head: bool = True,
    ) -> Any:
        """An AnimalPose3DArray of ``poses`` in ``skeleton``'s order (``head``: with head poses)."""
        return self.T["muppet3d_ros/msg/AnimalPose3DArray"](
            header=self.header(stamp_ns, frame_id),
            keypoint_names=list(skeleton.keypoints),
            cameras=list(cameras),
            animals=animal_pose_msgs(poses, self.pose_types, skeleton if head else None),
            frame_sets_shed=0,
        )
