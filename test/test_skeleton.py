"""Skeleton priors: bone lengths learned online, few-view keypoints placed by them."""

from __future__ import annotations

import numpy as np

from muppet3d_ros.core.keypoints import BOTTOM_KEEL, NUM_KEYPOINTS, PIGEON
from muppet3d_ros.core.skeleton import SkeletonBank, SkeletonConfig

BONES = PIGEON.bones


def _pose(rng: np.random.Generator) -> np.ndarray:
    """A fixed body shape, moved and turned at random: ``(1, K, 3)``."""
    shape = np.random.default_rng(0).uniform(-0.05, 0.05, (NUM_KEYPOINTS, 3))
    angle = rng.uniform(0, 2 * np.pi)
    c, s = np.cos(angle), np.sin(angle)
    R = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])
    return (shape @ R.T + rng.uniform(-0.5, 0.5, 3))[None]


def test_lengths_are_learned_robustly_and_place_a_wrong_keel() -> None:
    rng = np.random.default_rng(1)
    bank = SkeletonBank(SkeletonConfig())
    bank.add(np.array([7]))
    views = np.full((1, NUM_KEYPOINTS), 4)
    truth = None
    for i in range(60):
        truth = _pose(rng)
        seen = truth + rng.normal(0, 0.002, truth.shape)
        if i % 10 == 0:
            seen[0, BOTTOM_KEEL] += 0.08  # a wrong view now and then must not teach
        bank.learn(seen, views)
    a, b = BONES[:, 0], BONES[:, 1]
    true_len = np.linalg.norm(truth[0, a] - truth[0, b], axis=-1)
    np.testing.assert_allclose(bank.length[0], true_len, atol=0.004)

    # The keel from two views, 5 cm off; the prediction is 1 cm off.
    measured = truth.copy()
    measured[0, BOTTOM_KEEL] += [0.05, 0, 0]
    predicted = truth.copy()
    predicted[0, BOTTOM_KEEL] += [0, 0.01, 0]
    few = views.copy()
    few[0, BOTTOM_KEEL] = 2
    conf = np.full((1, NUM_KEYPOINTS), 0.8)
    points, new_conf, placed = bank.place(measured, few, conf, predicted)
    assert placed[0, BOTTOM_KEEL] and placed.sum() == 1
    assert np.linalg.norm(points[0, BOTTOM_KEEL] - truth[0, BOTTOM_KEEL]) < 0.01
    assert new_conf[0, BOTTOM_KEEL] < conf[0, BOTTOM_KEEL]
    # A two-view keel that agrees with the bones is left alone.
    points, _, placed = bank.place(truth, few, conf, predicted)
    assert not placed.any() and np.array_equal(points, truth)


def test_an_animal_seen_by_two_views_has_its_one_wrong_keypoint_placed_by_the_others() -> None:
    """No keypoint is well seen; the partners that agree with each other vouch for the pose."""
    rng = np.random.default_rng(2)
    bank = SkeletonBank(SkeletonConfig())
    bank.add(np.array([1]))
    for _ in range(30):
        bank.learn(_pose(rng) + rng.normal(0, 0.002, (1, NUM_KEYPOINTS, 3)), np.full((1, 9), 4))
    truth = _pose(rng)
    two = np.full((1, NUM_KEYPOINTS), 2)
    conf = np.full((1, NUM_KEYPOINTS), 0.5)
    noisy = truth + rng.normal(0, 0.004, truth.shape)
    # Each keypoint a few mm off, as two views place them: nothing to place.
    points, _, placed = bank.place(noisy, two, conf, truth)
    assert not placed.any() and np.array_equal(points, noisy)
    # One of them 15 cm off (a wrong view), the prediction 1 cm from the truth.
    wrong = noisy.copy()
    wrong[0, BOTTOM_KEEL] += [0.0, 0.15, -0.05]
    predicted = truth + np.array([0.01, 0.0, 0.0])
    points, new_conf, placed = bank.place(wrong, two, conf, predicted)
    assert placed[0, BOTTOM_KEEL] and placed.sum() == 1
    assert np.linalg.norm(points[0, BOTTOM_KEEL] - truth[0, BOTTOM_KEEL]) < 0.015
    assert new_conf[0, BOTTOM_KEEL] < conf[0, BOTTOM_KEEL]


def test_rows_follow_the_identities() -> None:
    bank = SkeletonBank()
    bank.add(np.array([5, 2]))
    bank.add(np.array([3]))
    assert bank.ids.tolist() == [2, 3, 5]
    bank.remove(np.array([3]))
    assert bank.ids.tolist() == [2, 5] and bank.length.shape == (2, len(BONES))
