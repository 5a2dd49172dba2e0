"""The pose node as a real process over loopback DDS: images in, detections out, headers kept."""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest
from pose_fixtures import synthetic_image
from ros_process import STARTUP_S, spin_until, start, stop
from sensor_msgs.msg import CompressedImage, Image

from muppet3d_ros.core.keypoints import KEYPOINT_NAMES
from muppet3d_ros.msg import Detection2DArray

BASE_NS = 1_700_000_000_000_000_000


def _stamp(msg, k: int, frame_id: str) -> None:
    msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(BASE_NS + k * 33_333_333, 10**9)
    msg.header.frame_id = frame_id


def _ns(msg) -> int:
    return msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec


def _collect(node, topics: list[str]) -> dict[str, list[Detection2DArray]]:
    got: dict[str, list[Detection2DArray]] = {t: [] for t in topics}
    for t in topics:
        node.create_subscription(Detection2DArray, t, got[t].append, 10)
    return got


def test_compressed_images_give_detections_with_their_headers(node, weights):
    proc = start(
        "pose_node",
        [
            "--ros-args",
            "-r",
            "__ns:=/cam0",
            "-p",
            f"weights:={weights}",
            "-p",
            "score_threshold:=0.0",
            "-p",
            "max_animals:=3",
        ],
    )
    try:
        pub = node.create_publisher(CompressedImage, "/cam0/image_raw/compressed", 10)
        got = _collect(node, ["/cam0/detections"])["/cam0/detections"]
        assert spin_until(node, lambda: pub.get_subscription_count() > 0, timeout=STARTUP_S), proc
        rng = np.random.default_rng(0)
        image, _, _ = synthetic_image(rng, 2, (320, 192))
        jpeg = cv2.imencode(".jpg", image)[1].tobytes()
        sent = []
        for k in range(6):
            msg = CompressedImage(format="jpeg", data=jpeg)
            if k == 2:
                msg.data = b"\xff\xd8 not a jpeg"  # corrupt: reported, then the node goes on
            _stamp(msg, k, "cam0_optical_frame")
            pub.publish(msg)
            if k != 2:
                sent.append(_ns(msg))
            if k == 2:
                # Give the node time to reject it before a newer frame would replace it.
                spin_until(node, lambda: False, timeout=1.5)
            n_sent = len(sent)
            spin_until(node, lambda: len(got) >= n_sent, timeout=10)  # noqa: B023
        assert spin_until(node, lambda: len(got) >= 4, timeout=10)
        stamps = [_ns(m) for m in got]
        assert set(stamps) <= set(sent) and stamps == sorted(stamps)
        assert sent[-1] in stamps  # frames after the corrupt one are still served
        m = got[-1]
        assert m.header.frame_id == "cam0_optical_frame" and m.camera_name == "cam0"
        assert (m.image_width, m.image_height) == (320, 192)
        assert list(m.keypoint_names) == list(KEYPOINT_NAMES)
        assert len(m.detections) == 3 and len(m.detections[0].keypoints) == 9
    finally:
        code, out = stop(proc)
    assert code == 0, out
    assert "not decodable" in out


def test_one_node_batches_several_cameras_of_raw_images_with_the_flip_test(node, weights):
    proc = start(
        "pose_node",
        [
            "--ros-args",
            "-p",
            f"weights:={weights}",
            "-p",
            "cameras:=[camA, camB]",
            "-p",
            "compressed:=false",
            "-p",
            "score_threshold:=0.0",
            "-p",
            "batch_wait_s:=0.5",
            "-p",
            "flip_test:=true",
        ],
    )
    try:
        pubs = {c: node.create_publisher(Image, f"/{c}/image_raw", 10) for c in ("camA", "camB")}
        got = _collect(node, ["/camA/detections", "/camB/detections"])
        assert spin_until(
            node, lambda: all(p.get_subscription_count() for p in pubs.values()), timeout=30
        ), proc
        image, _, _ = synthetic_image(np.random.default_rng(1), 1, (320, 192))
        bad = Image(height=4, width=4, encoding="32FC1", step=16, data=bytes(64))
        _stamp(bad, 0, "camA_optical_frame")
        # Best-effort input may lose a message while discovery settles: send it a few
        # times, each one rejected alone after batch_wait_s.
        spin_until(node, lambda: False, timeout=1.0)
        for _ in range(3):
            pubs["camA"].publish(bad)
            spin_until(node, lambda: False, timeout=0.7)
        for k in (1, 2):
            for cam, pub in pubs.items():
                rgb = image[:, :, ::-1]
                msg = Image(
                    height=192,
                    width=320,
                    encoding="rgb8",
                    step=960,
                    data=np.ascontiguousarray(rgb).tobytes(),
                )
                _stamp(msg, k, f"{cam}_optical_frame")
                pub.publish(msg)
            spin_until(node, lambda k=k: all(len(v) >= k for v in got.values()), timeout=10)
        assert all(len(v) == 2 for v in got.values()), {k: len(v) for k, v in got.items()}
        for cam in ("camA", "camB"):
            msgs = got[f"/{cam}/detections"]
            assert [_ns(m) - BASE_NS for m in msgs] == [33_333_333, 66_666_666]
            assert msgs[0].camera_name == cam and msgs[0].header.frame_id == f"{cam}_optical_frame"
        # Same image in both cameras, one forward pass: the same detections.
        a, b = got["/camA/detections"][0], got["/camB/detections"][0]
        assert [d.x1 for d in a.detections] == pytest.approx([d.x1 for d in b.detections])
    finally:
        code, out = stop(proc)
    assert code == 0, out
    assert "unsupported encoding '32FC1'" in out
    assert "flip_test=True" in out


def test_missing_weights_fail_fast_with_what_to_fix(tmp_path):
    t0 = time.monotonic()
    proc = start("pose_node", ["--ros-args", "-p", f"weights:={tmp_path / 'missing.pt'}"])
    out, _ = proc.communicate(timeout=60)
    assert proc.returncode == 2
    assert "missing.pt" in out and "does not exist" in out and "muppet3d train" in out
    assert time.monotonic() - t0 < 60
