"""A pose node in a camera namespace announces shed captures where the fusion node listens."""

from __future__ import annotations

import numpy as np
import pytest
from pose_fixtures import synthetic_image
from ros_process import STARTUP_S, spin_until, start, stop
from sensor_msgs.msg import Image
from std_msgs.msg import Header

BASE_NS = 1_700_000_000_000_000_000


@pytest.mark.parametrize(
    ("params", "topic"),
    [([], "/muppet3d/frames_shed"), (["-p", "shed_topic:=/lab/shed"], "/lab/shed")],
    ids=["default", "parameter"],
)
def test_pose_node_under_a_camera_namespace_announces_sheds_on_the_absolute_topic(
    node, weights, params, topic
):
    proc = start(
        "pose_node",
        [
            "--ros-args",
            "-r",
            "__ns:=/cam3",
            "-p",
            f"weights:={weights}",
            "-p",
            "compressed:=false",
            *params,
        ],
    )
    try:
        pub = node.create_publisher(Image, "/cam3/image_raw", 10)
        sheds: list[Header] = []
        in_namespace: list[Header] = []
        node.create_subscription(Header, topic, sheds.append, 10)
        node.create_subscription(Header, "/cam3/muppet3d/frames_shed", in_namespace.append, 10)
        assert spin_until(node, lambda: pub.get_subscription_count() > 0, timeout=STARTUP_S), proc
        image, _, _ = synthetic_image(np.random.default_rng(0), 1, (320, 192))
        k = 0
        # Bursts faster than the model keeps whole captures waiting, so the node sheds
        # some; repeated until one is announced (discovery may eat the first ones).
        for _ in range(20):
            for _ in range(30):
                msg = Image(height=192, width=320, encoding="bgr8", step=960, data=image.tobytes())
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(
                    BASE_NS + k * 33_333_333, 10**9
                )
                msg.header.frame_id = "cam3_optical_frame"
                pub.publish(msg)
                k += 1
            if spin_until(node, lambda: bool(sheds), timeout=1.0):
                break
        assert sheds, f"no shed capture announced on {topic}"
        assert sheds[0].frame_id == "cam3"
        assert not in_namespace
    finally:
        code, out = stop(proc)
    assert code == 0, out
