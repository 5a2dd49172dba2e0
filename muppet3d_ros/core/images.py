"""Image messages (``sensor_msgs/Image`` and ``CompressedImage``) to BGR arrays, without cv_bridge.

Works on rclpy messages and on messages deserialised by rosbags alike (same
field names), so the live pose node and the offline pipeline decode images
with the same code.
"""

from __future__ import annotations

from typing import Any

import cv2
import numpy as np

# encoding -> (channels, OpenCV conversion to BGR or None)
ENCODINGS: dict[str, tuple[int, int | None]] = {
    "bgr8": (3, None),
    "rgb8": (3, cv2.COLOR_RGB2BGR),
    "bgra8": (4, cv2.COLOR_BGRA2BGR),
    "rgba8": (4, cv2.COLOR_RGBA2BGR),
    "mono8": (1, cv2.COLOR_GRAY2BGR),
}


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
    channels, conversion = ENCODINGS[msg.encoding]
    h, w, step = int(msg.height), int(msg.width), int(msg.step)
    if h == 0 or w == 0:
        raise ImageError("empty", f"empty image ({w}x{h})")
    if step < w * channels or len(msg.data) < step * h:
        raise ImageError(
            "size",
            f"{msg.encoding} image {w}x{h} with step {step} needs {step * h} bytes "
            f"(step >= {w * channels}), message has {len(msg.data)}",
        )
    rows = np.frombuffer(bytes(msg.data), np.uint8, count=step * h).reshape(h, step)
    image = rows[:, : w * channels].reshape(h, w, channels)
    return np.ascontiguousarray(image) if conversion is None else cv2.cvtColor(image, conversion)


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
