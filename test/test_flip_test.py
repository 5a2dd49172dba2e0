"""The flip test: mirrored detections map back exactly, merge by box, and help the shipped model."""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pytest
import torch

from muppet3d_ros.core import flip_test
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import INDEX, KEYPOINT_NAMES, NUM_KEYPOINTS
from muppet3d_ros.models.base import PoseEstimator
from muppet3d_ros.models.evaluate import pose_accuracy
from muppet3d_ros.models.factory import default_weights, load_estimator

WIDTH, HEIGHT = 64, 32
LEFT, RIGHT = INDEX["hd_leftEye"], INDEX["hd_rightEye"]


def _det(boxes, keypoints, scores=None) -> Detections:
    boxes = np.asarray(boxes, float)
    scores = np.ones(len(boxes)) if scores is None else scores
    return Detections(boxes, scores, np.asarray(keypoints, float), image_size=(WIDTH, HEIGHT))


def _animal(x0: float) -> np.ndarray:
    """Keypoints of one animal, x spread from ``x0`` (keypoint k at x0 + k), confidence 0.8."""
    kp = np.zeros((NUM_KEYPOINTS, 3))
    kp[:, 0] = x0 + np.arange(NUM_KEYPOINTS)
    kp[:, 1] = 10.0 + np.arange(NUM_KEYPOINTS) / 2
    kp[:, 2] = 0.8
    return kp


def test_unmirror_maps_x_to_width_minus_x_and_swaps_left_and_right() -> None:
    kp = _animal(3.0)
    det = _det([[2.0, 5.0, 14.0, 20.0]], [kp])
    # The same animal as a model sees it in the mirror, written out by keypoint name:
    # what was its left eye is now on the image's other side and looks like a right eye.
    seen = kp.copy()
    seen[:, 0] = WIDTH - kp[:, 0]
    for a, b in (("hd_leftEye", "hd_rightEye"), ("bp_leftShoulder", "bp_rightShoulder")):
        seen[[INDEX[a], INDEX[b]]] = seen[[INDEX[b], INDEX[a]]]
    mirrored = _det([[WIDTH - 14.0, 5.0, WIDTH - 2.0, 20.0]], [seen])
    back = flip_test.unmirror(mirrored, WIDTH)
    np.testing.assert_array_equal(back.boxes, det.boxes)
    np.testing.assert_array_equal(back.keypoints, det.keypoints)


def test_merge_pairs_by_box_averages_and_keeps_what_one_pass_alone_sees() -> None:
    a, b = _animal(2.0), _animal(40.0)
    det = _det([[1.0, 5.0, 12.0, 20.0], [39.0, 5.0, 50.0, 20.0], [20.0, 0.0, 30.0, 4.0]], [a, b, a])
    # The mirror pass: the two animals in the other order, 1 px to the right, a keypoint
    # the image pass missed, one it did not place, and an animal only it found.
    a2, b2 = a.copy(), b.copy()
    a2[:, 0] += 1.0
    b2[:, 0] += 1.0
    a2[3] = [np.nan, np.nan, 0.0]
    det.keypoints[1, 5] = [np.nan, np.nan, 0.0]
    extra = _animal(55.0)
    mirrored = _det(
        [[40.0, 5.0, 51.0, 20.0], [2.0, 5.0, 13.0, 20.0], [55.0, 22.0, 63.0, 31.0]],
        [b2, a2, extra],
        scores=np.array([0.6, 0.4, 0.9]),
    )
    out = flip_test.merge(det, mirrored)
    assert len(out) == 3  # the mirror's extra animal is not added
    np.testing.assert_allclose(out.boxes[0], [1.5, 5.0, 12.5, 20.0])
    np.testing.assert_allclose(out.scores, [0.7, 0.8, 1.0])
    both = np.arange(NUM_KEYPOINTS) != 3
    np.testing.assert_allclose(out.keypoints[0, both, 0], a[both, 0] + 0.5)
    np.testing.assert_allclose(out.keypoints[0, 3], [a[3, 0], a[3, 1], 0.4])  # image pass only
    np.testing.assert_allclose(out.keypoints[1, 5], [b2[5, 0], b2[5, 1], 0.4])  # mirror only
    np.testing.assert_array_equal(out.keypoints[2], det.keypoints[2])  # unmatched: as it was
    assert out.image_size == det.image_size


def test_merge_of_empty_passes() -> None:
    empty = Detections.empty(image_size=(WIDTH, HEIGHT))
    one = _det([[1.0, 5.0, 12.0, 20.0]], [_animal(2.0)])
    assert len(flip_test.merge(empty, one)) == 0
    np.testing.assert_array_equal(flip_test.merge(one, empty).keypoints, one.keypoints)


class _BrightPixels(PoseEstimator):
    """An exact model of a toy image: the eyes are its two bright pixels, the left eye
    the one further left in the image, placed at the pixel's centre; every other
    keypoint sits midway between them."""

    keypoint_names = tuple(reversed(KEYPOINT_NAMES))  # not the canonical order
    device = torch.device("cpu")

    def __init__(self, flip: bool) -> None:
        super().__init__(score_threshold=0.0, max_animals=1, flip_test=flip)
        self.batches: list[int] = []

    def _predict_raw(self, images: Sequence[np.ndarray]):
        self.batches.append(len(images))
        out = []
        for image in images:
            ys, xs = np.nonzero(image[..., 0] > 128)
            order = np.argsort(xs)
            centres = np.stack([xs[order] + 0.5, ys[order] + 0.5], 1)
            left, right = centres[0], centres[1]
            kp = np.tile([*(left + right) / 2, 0.9], (NUM_KEYPOINTS, 1))
            kp[self.keypoint_names.index("hd_leftEye"), :2] = left
            kp[self.keypoint_names.index("hd_rightEye"), :2] = right
            box = [centres[:, 0].min() - 2, centres[:, 1].min() - 2]
            box += [centres[:, 0].max() + 2, centres[:, 1].max() + 2]
            out.append((np.array([box]), np.array([0.9]), kp[None]))
        return out


def test_an_exact_model_gives_the_same_keypoints_with_the_flip_test_in_one_batch() -> None:
    images = []
    for left, right in (((5, 10), (20, 12)), ((0, 0), (63, 31))):  # the edge pixels too
        image = np.zeros((HEIGHT, WIDTH, 3), np.uint8)
        for x, y in (left, right):
            image[y, x] = 255
        images.append(image)
    plain, flipped = _BrightPixels(False), _BrightPixels(True)
    expected = plain.predict(images)
    got = flipped.predict(images)
    assert flipped.batches == [4]  # the images and their mirrors in one forward pass
    for e, g in zip(expected, got, strict=True):
        np.testing.assert_allclose(g.keypoints, e.keypoints, atol=1e-12)
        np.testing.assert_allclose(g.boxes, e.boxes, atol=1e-12)
        assert g.keypoints[0, LEFT, 0] < g.keypoints[0, RIGHT, 0]


@pytest.fixture(scope="module")
def rendered():
    from muppet3d_ros.sim.render import Renderer
    from muppet3d_ros.sim.scenario import Scenario
    from muppet3d_ros.sim.sequence import generate

    seq = generate(Scenario(n_animals=10, duration_s=0.5, seed=91))
    renderer = Renderer(seq.rig, len(seq.ids), seed=91)
    views = [(t, c) for t in range(0, seq.n_frames, 3) for c in range(len(seq.rig))]
    images = [renderer.render(seq, t, c) for t, c in views]
    truth = [seq.gt_detections(t, c) for t, c in views]
    return images, truth


def test_the_shipped_model_places_keypoints_closer_with_the_flip_test(rendered) -> None:
    images, truth = rendered
    boxes = [t.boxes for t in truth]
    keypoints = [t.keypoints for t in truth]
    scores = {}
    for flip in (False, True):
        est = load_estimator("fast", default_weights("fast"), device="cpu", flip_test=flip)
        assert est.flip_test is flip
        scores[flip] = pose_accuracy(est.predict(images), boxes, keypoints)
    assert scores[True]["recall"] >= scores[False]["recall"] - 0.01
    assert scores[True]["mean_px"] < scores[False]["mean_px"]
    assert scores[True]["median_px"] < scores[False]["median_px"]
