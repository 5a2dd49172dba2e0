"""Image messages (``sensor_msgs/Image`` and ``CompressedImage``) to BGR arrays, without cv_bridge.

Works on rclpy messages and on messages deserialised by rosbags alike (same
field names), so the live pose node and the offline pipeline decode images
with the same code.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

# encoding -> (channels, bytes per channel, OpenCV conversion to BGR or None). The
# names are sensor_msgs/image_encodings'; camera drivers publish all of these.
# OpenCV's Bayer codes name the 2x2 pattern by its top-left cell as ROS does
# (COLOR_BayerRGGB2BGR and the rest, OpenCV >= 4.5).
ENCODINGS: dict[str, tuple[int, int, int | None]] = {
    "bgr8": (3, 1, None),
    "rgb8": (3, 1, cv2.COLOR_RGB2BGR),
    "bgra8": (4, 1, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, 1, cv2.COLOR_RGBA2BGR),
    "mono8": (1, 1, cv2.COLOR_GRAY2BGR),
    "mono16": (1, 2, cv2.COLOR_GRAY2BGR),
    "bayer_rggb8": (1, 1, cv2.COLOR_BayerRGGB2BGR),
    "bayer_bggr8": (1, 1, cv2.COLOR_BayerBGGR2BGR),
    "bayer_gbrg8": (1, 1, cv2.COLOR_BayerGBRG2BGR),
    "bayer_grbg8": (1, 1, cv2.COLOR_BayerGRBG2BGR),
    # ROS's "yuv422" is UYVY byte order, "yuv422_yuy2" is YUYV; both have aliases.
    "yuv422": (2, 1, cv2.COLOR_YUV2BGR_UYVY),
    "uyvy": (2, 1, cv2.COLOR_YUV2BGR_UYVY),
    "yuv422_yuy2": (2, 1, cv2.COLOR_YUV2BGR_YUY2),
    "yuyv": (2, 1, cv2.COLOR_YUV2BGR_YUY2),
}
# 16-bit grey to 8 bits as cv_bridge does (65535 -> 255), so a 16-bit camera
# gives the pose model the same picture its 8-bit mode would.
MONO16_SCALE = 255.0 / 65535.0


class ImageError(ValueError):
    """An image message that cannot be decoded; ``reason`` names the counter."""

    def __init__(self, reason: str, message: str) -> None:
        super().__init__(message)
        self.reason = reason


def image_to_bgr(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/Image`` as a BGR ``uint8`` array (copied), or :class:`ImageError`."""
    if msg.encoding not in ENCODINGS:
        raise ImageError(
            "encoding",
            f"unsupported encoding {msg.encoding!r}; publish one of {sorted(ENCODINGS)} "
            "(or compressed images with compressed:=true)",
        )
    channels, size, conversion = ENCODINGS[msg.encoding]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0:
        raise ImageError("empty", f"empty image ({w}x{h})")
    if step < w * channels * size or len(msg.data) < step * h:
        raise ImageError(
            "size",
            f"{msg.encoding} image {w}x{h} with step {step} needs {step * h} bytes "
            f"(step >= {w * channels * size}), message has {len(msg.data)}",
        )
    if channels == 2 and w % 2:
        raise ImageError("size", f"{msg.encoding} image width {w} is odd; YUV 4:2:2 pairs pixels")
    rows = np.frombuffer(bytes(msg.data), np.uint8, count=step * h).reshape(h, step)
    image = rows[:, : w * channels * size]
    if size == 2:
        order = ">u2" if msg.is_bigendian else "<u2"
        grey = np.ascontiguousarray(image).view(order).reshape(h, w)
        image = cv2.convertScaleAbs(grey, alpha=MONO16_SCALE)
    image = image.reshape(h, w, channels) if channels > 1 else image.reshape(h, w)
    if conversion is None:
        return np.ascontiguousarray(image)
    return cv2.cvtColor(np.ascontiguousarray(image), conversion)


def compressed_to_bgr(msg: Any) -> np.ndarray:
    """A ``sensor_msgs/CompressedImage`` (JPEG, PNG ...) as BGR ``uint8`` or :class:`ImageError`."""
    if len(msg.data) == 0:
        raise ImageError("empty", f"empty compressed image (format {msg.format!r})")
    image = cv2.imdecode(np.frombuffer(bytes(msg.data), np.uint8), cv2.IMREAD_COLOR)
    if image is None:
        raise ImageError(
            "corrupt",
            f"compressed image ({len(msg.data)} bytes, format {msg.format!r}) is not "
            "decodable by OpenCV (corrupt, truncated or an unsupported format)",
        )
    return image


def decode_image(msg: Any, msgtype: str) -> np.ndarray:
    """BGR array of an image message of ``msgtype`` (``.../CompressedImage`` or ``.../Image``)."""
    return compressed_to_bgr(msg) if msgtype.endswith("CompressedImage") else image_to_bgr(msg)
