"""Image messages to BGR arrays: encodings, row padding, and the errors bad images give."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
from sensor_msgs.msg import CompressedImage, Image

from muppet3d_ros.core.images import ImageError, compressed_to_bgr, image_to_bgr

BGR = np.arange(4 * 5 * 3, dtype=np.uint8).reshape(4, 5, 3)


def _image(array: np.ndarray, encoding: str, pad: int = 0) -> Image:
    h, w = array.shape[:2]
    rows = array.reshape(h, -1)
    rows = np.concatenate([rows, np.zeros((h, pad), np.uint8)], axis=1)
    return Image(height=h, width=w, encoding=encoding, step=rows.shape[1], data=rows.tobytes())


@pytest.mark.parametrize(
    ("encoding", "array"),
    [
        ("bgr8", BGR),
        ("rgb8", BGR[:, :, ::-1]),
        ("bgra8", np.concatenate([BGR, np.full((4, 5, 1), 255, np.uint8)], 2)),
        ("rgba8", np.concatenate([BGR[:, :, ::-1], np.full((4, 5, 1), 9, np.uint8)], 2)),
    ],
)
def test_colour_encodings_with_row_padding(encoding, array):
    np.testing.assert_array_equal(
        image_to_bgr(_image(np.ascontiguousarray(array), encoding, 3)), BGR
    )


def test_mono8_becomes_grey_bgr():
    grey = BGR[:, :, 0].copy()
    out = image_to_bgr(_image(grey, "mono8"))
    assert out.shape == (4, 5, 3) and (out == grey[..., None]).all()


def test_bad_raw_images_say_what_is_wrong():
    with pytest.raises(ImageError, match="unsupported encoding '16UC1'") as err:
        image_to_bgr(Image(height=2, width=2, encoding="16UC1", step=4, data=bytes(8)))
    assert err.value.reason == "encoding"
    with pytest.raises(ImageError, match="needs 60 bytes") as err:
        image_to_bgr(Image(height=4, width=5, encoding="bgr8", step=15, data=bytes(59)))
    assert err.value.reason == "size"
    with pytest.raises(ImageError, match="empty"):
        image_to_bgr(Image(height=0, width=5, encoding="bgr8", step=15))


def test_compressed_round_trip_and_corrupt_data():
    big = cv2.resize(BGR, (40, 32), interpolation=cv2.INTER_NEAREST)
    png = cv2.imencode(".png", big)[1].tobytes()
    np.testing.assert_array_equal(compressed_to_bgr(CompressedImage(format="png", data=png)), big)
    with pytest.raises(ImageError, match="not decodable") as err:
        compressed_to_bgr(CompressedImage(format="jpeg", data=png[:20]))
    assert err.value.reason == "corrupt"
    with pytest.raises(ImageError, match="empty compressed image"):
        compressed_to_bgr(CompressedImage(format="jpeg"))


# Two colour halves (split on an even column, so YUV 4:2:2 pairs and Bayer cells
# never straddle it); red and blue differ, so a swapped pattern shows.
HALVES = np.zeros((6, 8, 3), np.uint8)
HALVES[:, :4] = (30, 120, 200)
HALVES[:, 4:] = (210, 60, 90)
YUV_ORDERS = {"yuv422": "UYVY", "uyvy": "UYVY", "yuv422_yuy2": "YUYV", "yuyv": "YUYV"}
BAYER_OFFSETS = {  # encoding -> (row, column) of R and of B in the 2x2 cell
    "bayer_rggb8": ((0, 0), (1, 1)),
    "bayer_bggr8": ((1, 1), (0, 0)),
    "bayer_gbrg8": ((1, 0), (0, 1)),
    "bayer_grbg8": ((0, 1), (1, 0)),
}


def _bayer(bgr: np.ndarray, encoding: str) -> np.ndarray:
    """The raw sensor mosaic a Bayer camera would give for ``bgr``."""
    (ry, rx), (by, bx) = BAYER_OFFSETS[encoding]
    mosaic = bgr[:, :, 1].copy()
    mosaic[ry::2, rx::2] = bgr[ry::2, rx::2, 2]
    mosaic[by::2, bx::2] = bgr[by::2, bx::2, 0]
    return mosaic


def _yuv422(bgr: np.ndarray, order: str) -> np.ndarray:
    """Packed YUV 4:2:2 (BT.601, video range) by its formula; ``order`` is "UYVY" or "YUYV"."""
    b, g, r = (bgr[..., i].astype(float) / 255 for i in range(3))
    y = 16 + 65.481 * r + 128.553 * g + 24.966 * b
    u = 128 - 37.797 * r - 74.203 * g + 112.0 * b
    v = 128 + 112.0 * r - 93.786 * g - 18.214 * b
    h, w = y.shape
    out = np.zeros((h, w, 2))
    out[:, :, 1 if order == "UYVY" else 0] = y
    chroma = np.where(np.arange(w) % 2 == 0, u, v)  # U for even pixels, V for odd
    out[:, :, 0 if order == "UYVY" else 1] = chroma
    return np.clip(np.round(out), 0, 255).astype(np.uint8)


def _mono16(grey: np.ndarray, bigendian: bool) -> Image:
    rows = (grey.astype(np.uint16) * 257).astype(">u2" if bigendian else "<u2")
    msg = _image(rows.view(np.uint8).reshape(grey.shape[0], -1), "mono16", 4)
    msg.width, msg.is_bigendian = grey.shape[1], bigendian
    return msg


@pytest.mark.parametrize(
    ("encoding", "make", "tolerance"),
    [
        ("bgr8", lambda: _image(HALVES, "bgr8"), 0),
        ("rgb8", lambda: _image(np.ascontiguousarray(HALVES[..., ::-1]), "rgb8"), 0),
        *[(e, lambda e=e: _image(_bayer(HALVES, e), e, 2), 0) for e in BAYER_OFFSETS],
        *[(e, lambda e=e, o=o: _image(_yuv422(HALVES, o), e, 4), 2) for e, o in YUV_ORDERS.items()],
    ],
)
def test_driver_encodings_give_the_same_bgr(encoding, make, tolerance):
    out = image_to_bgr(make()).astype(int)
    assert out.shape == HALVES.shape
    # Demosaicing interpolates across the colour edge; compare away from it.
    inside = np.r_[0:3, 5:8] if encoding.startswith("bayer") else slice(None)
    assert np.abs(out[:, inside] - HALVES[:, inside]).max() <= tolerance


@pytest.mark.parametrize("bigendian", [False, True])
def test_mono16_scales_to_grey_bgr(bigendian):
    grey = HALVES[:, :, 1].copy()
    out = image_to_bgr(_mono16(grey, bigendian))
    assert out.shape == (6, 8, 3) and (out == grey[..., None]).all()


def test_odd_width_yuv_is_refused():
    with pytest.raises(ImageError, match="odd") as err:
        image_to_bgr(Image(height=2, width=3, encoding="yuv422", step=6, data=bytes(12)))
    assert err.value.reason == "size"
