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
