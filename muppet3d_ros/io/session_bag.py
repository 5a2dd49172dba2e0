"""Write a :class:`~muppet3d_ros.io.session.Session` as a rosbag2 bag (MCAP) the pipeline reads.

Topics, as in the simulator's bags (:mod:`muppet3d_ros.sim.export`):

- ``/muppet3d/calibration`` RigCalibration, ``/tf_static`` (world -> every
  optical frame) and ``/<cam>/camera_info``, latched, once, at frame 0's stamp;
- ``/<cam>/image_raw/compressed`` JPEG CompressedImage per frame of a camera
  with images (JPEG files are passed on as they are, video frames encoded);
- ``/<cam>/detections`` Detection2DArray per frame of a camera with
  predictions, keypoints in the session skeleton's order (NaN, confidence 0
  where missing), track_id -1; a frame without instances has an empty array.

Every message of frame ``i`` carries the stamp ``session.stamp_ns(i)`` in its
header and as its log time, the same in every camera.
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

from muppet3d_ros.bag.messages import (
    CALIBRATION_TOPIC,
    JPEG_QUALITY,
    TF_STATIC_TOPIC,
    MessageBuilder,
    camera_info_topic,
    detections_topic,
    image_topic,
)
from muppet3d_ros.bag.writer import BagWriter
from muppet3d_ros.io.frames import Frame
from muppet3d_ros.io.session import Session


def write_session_bag(
    session: Session,
    path: str | Path,
    images: bool = True,
    max_frames: int | None = None,
    jpeg_quality: int = JPEG_QUALITY,
) -> dict[str, int]:
    """Write ``session`` (its first ``max_frames`` frames) to a new bag at ``path``.

    ``images=False`` leaves the image topics out. Returns the message count per topic.
    """
    msgs = MessageBuilder(jpeg_quality)
    total = session.frame_count if max_frames is None else min(max_frames, session.frame_count)
    t0 = session.stamp_ns(0)
    with_images = {
        c.camera.name: c.images for c in session.cameras if images and c.images is not None
    }
    with BagWriter(path, msgs.ts) as bag:
        bag.add_topic(TF_STATIC_TOPIC, "tf2_msgs/msg/TFMessage", latched=True)
        bag.add_topic(CALIBRATION_TOPIC, "muppet3d_ros/msg/RigCalibration", latched=True)
        for src in session.cameras:
            name = src.camera.name
            bag.add_topic(camera_info_topic(name), "sensor_msgs/msg/CameraInfo", latched=True)
            if name in with_images:
                bag.add_topic(image_topic(name, raw=False), "sensor_msgs/msg/CompressedImage")
            if src.predictions is not None:
                bag.add_topic(detections_topic(name), "muppet3d_ros/msg/Detection2DArray")

        bag.write(TF_STATIC_TOPIC, t0, msgs.tf_static(t0, session.rig))
        bag.write(CALIBRATION_TOPIC, t0, msgs.rig_calibration(t0, session.rig))
        for src in session.cameras:
            bag.write(camera_info_topic(src.camera.name), t0, msgs.camera_info(t0, src.camera))
        streams: dict[str, Iterator[Frame]] = {
            name: frames.frames(limit=total) for name, frames in with_images.items()
        }
        pending = {name: next(it, None) for name, it in streams.items()}
        for f in range(total):
            stamp = session.stamp_ns(f)
            for src in session.cameras:
                cam = src.camera
                frame = pending.get(cam.name)
                if frame is not None and frame.index == f:
                    msg = (
                        msgs.jpeg(stamp, cam, frame.jpeg)
                        if frame.jpeg is not None
                        else msgs.compressed(stamp, cam, frame.bgr)  # type: ignore[arg-type]
                    )
                    bag.write(image_topic(cam.name, raw=False), stamp, msg)
                    pending[cam.name] = next(streams[cam.name], None)
                if src.predictions is not None and f < src.frame_count:
                    det = src.predictions.detections(f, cam, stamp)
                    bag.write(detections_topic(cam.name), stamp, msgs.detections(det))
        return dict(bag.counts)
