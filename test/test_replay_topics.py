"""A replay into the live graph plays what cameras give, not what the graph makes itself."""

from __future__ import annotations

from muppet3d_ros.bag.reader import BagReader
from muppet3d_ros.bag.replay import replay_topics

SAMPLE = "bags/sample/bag"


def _sample_topics() -> dict[str, str]:
    with BagReader(SAMPLE) as bag:
        return {t: info.msgtype for t, info in bag.topics.items()}


def test_sample_bag_replays_images_camera_info_calibration_and_tf():
    played, left_out = replay_topics(_sample_topics())
    cams = [f"/cam{k}" for k in range(4)]
    images = [f"{c}/image_raw/compressed" for c in cams]
    infos = [f"{c}/camera_info" for c in cams]
    assert played == sorted([*images, *infos, "/muppet3d/calibration", "/tf_static"])
    assert {f"{c}/detections" for c in cams} <= set(left_out)
    assert "/ground_truth/poses" in left_out


def test_recorded_detections_replace_the_images_when_asked():
    played, left_out = replay_topics(_sample_topics(), detections=True)
    assert "/cam0/detections" in played and "/cam0/image_raw/compressed" in left_out
    assert "/cam0/ground_truth/detections" in left_out
    assert {"/cam0/camera_info", "/muppet3d/calibration", "/tf_static"} <= set(played)


def test_a_replay_for_some_cameras_plays_their_topics_in_one_image_transport():
    topics = {**_sample_topics(), "/cam0/image_raw": "sensor_msgs/msg/Image"}
    played, _ = replay_topics(topics, cameras=["cam0", "cam2"], compressed=True)
    assert played == sorted(
        [
            "/cam0/image_raw/compressed",
            "/cam2/image_raw/compressed",
            "/cam0/camera_info",
            "/cam2/camera_info",
            "/muppet3d/calibration",
            "/tf_static",
        ]
    )
    raw, _ = replay_topics(topics, cameras=["cam0"], compressed=False)
    assert "/cam0/image_raw" in raw and "/cam0/image_raw/compressed" not in raw
