"""Pose accuracy metrics on hand-built cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from muppet3d_ros.core.keypoints import BOTTOM_KEEL, KEYPOINT_NAMES
from muppet3d_ros.eval.pose_metrics import (
    align_by_assignment,
    align_by_identity,
    evaluate_poses,
    scale_2d,
    scale_3d,
)

K = len(KEYPOINT_NAMES)


def _bird(center: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return center + rng.uniform(-0.05, 0.05, size=(K, 3))


def _scene(frames: int = 4, birds: int = 3, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    centers = np.array([[0.0, 0.0, 0.5], [1.0, 0.0, 0.5], [0.0, 1.0, 0.5]])[:birds]
    return np.stack([np.stack([_bird(c, rng) for c in centers]) for _ in range(frames)])


def test_scale_3d_is_largest_pairwise_distance_and_ignores_missing():
    kp = np.full((K, 3), np.nan)
    kp[0] = [0, 0, 0]
    kp[1] = [3, 4, 0]
    kp[2] = [1, 0, 0]
    assert scale_3d(kp) == pytest.approx(5.0)
    kp[1] = np.nan
    assert scale_3d(kp) == pytest.approx(1.0)
    kp[2] = np.nan
    assert np.isnan(scale_3d(kp))


def test_scale_2d_is_largest_box_side():
    assert scale_2d(np.array([[10, 20, 40, 100]])) == pytest.approx([80.0])


def test_perfect_prediction_scores_full_marks():
    gt = _scene()
    summary, _ = evaluate_poses(gt, gt.copy())
    o = summary["overall"]
    assert o["rmse"] == 0 and o["median"] == 0 and o["pck05"] == 1 and o["pck10"] == 1
    assert o["count"] == gt.shape[0] * gt.shape[1] * K and o["missed"] == 0


def test_known_offsets_give_known_rmse_median_and_pck():
    gt = np.zeros((1, 1, K, 3))
    gt[0, 0, :, 0] = np.arange(K) * 0.01  # keypoints on a line: scale = 0.08 m
    pred = gt.copy()
    offsets = np.array([0.0, 0.001, 0.002, 0.003, 0.004, 0.005, 0.006, 0.007, 0.010])
    pred[0, 0, :, 1] += offsets
    summary, _ = evaluate_poses(gt, pred, match="identity", pred_ids=[[7]], gt_ids=[7])
    o = summary["overall"]
    assert o["rmse"] == pytest.approx(np.sqrt(np.mean(offsets**2)))
    assert o["median"] == pytest.approx(0.004)
    # thresholds 0.004 m and 0.008 m
    assert o["pck05"] == pytest.approx(5 / 9)
    assert o["pck10"] == pytest.approx(8 / 9)
    assert summary["per_keypoint"]["bp_tail"]["rmse"] == pytest.approx(0.010)


def test_missing_prediction_is_a_miss_for_pck_but_not_in_rmse():
    gt = _scene(frames=1, birds=1)
    pred = gt.copy()
    pred[0, 0, BOTTOM_KEEL] = np.nan
    gt_missing = gt.copy()
    gt_missing[0, 0, 0] = np.nan  # not scored at all
    summary, _ = evaluate_poses(gt_missing, pred)
    o = summary["overall"]
    assert o["count"] == K - 1 and o["missed"] == 1 and o["matched"] == K - 2
    assert o["rmse"] == 0
    assert o["pck10"] == pytest.approx((K - 2) / (K - 1))


def test_assignment_recovers_shuffled_animals_and_identity_uses_table():
    gt = _scene()
    perm = np.array([2, 0, 1])
    pred = gt[:, perm] + 0.001
    aligned = align_by_assignment(gt, pred)
    np.testing.assert_allclose(aligned, gt + 0.001)
    ids = np.array([10, 11, 12])
    by_id = align_by_identity(pred, np.tile(ids[perm], (gt.shape[0], 1)), ids)
    np.testing.assert_allclose(by_id, gt + 0.001)
    # A wrong identity table is scored as wrong, unlike assignment.
    wrong, _ = evaluate_poses(
        gt, pred, match="identity", pred_ids=np.tile(ids, (gt.shape[0], 1)), gt_ids=ids
    )
    assert wrong["overall"]["pck10"] < 0.5


def test_unmatched_ground_truth_animal_counts_as_missed_and_extra_prediction_is_ignored():
    gt = _scene(birds=2)
    # bird 1 is not predicted; an extra prediction lies 3 m away, beyond the gate
    pred = np.stack([gt[:, 0], gt[:, 1] + np.array([3.0, 0.0, 0.0])], axis=1)
    summary, _ = evaluate_poses(gt, pred, max_distance=0.2)
    o = summary["overall"]
    assert o["missed"] == gt.shape[0] * K
    assert o["pck10"] == pytest.approx(0.5)


def test_grouping_by_number_of_animals():
    one = _scene(frames=2, birds=1)
    two = _scene(frames=2, birds=2)
    gt = np.full((4, 2, K, 3), np.nan)
    gt[:2, :1] = one
    gt[2:] = two
    pred = gt.copy()
    pred[2:] += 0.5  # the two-bird frames are all wrong
    summary, _ = evaluate_poses(
        gt, pred, match="identity", pred_ids=np.tile([0, 1], (4, 1)), gt_ids=np.array([0, 1])
    )
    assert summary["per_num_animals"][1]["pck10"] == 1
    assert summary["per_num_animals"][2]["pck10"] == 0
    assert summary["overall"]["count"] == 2 * K + 4 * K


def test_2d_requires_boxes_and_uses_them_for_pck():
    gt = np.zeros((1, 1, K, 2))
    gt[0, 0, :, 0] = np.arange(K)
    pred = gt + np.array([3.0, 4.0])  # 5 px off everywhere
    box = np.array([[[0, 0, 100, 40]]])  # largest side 100 px: thresholds 5 and 10
    summary, _ = evaluate_poses(gt, pred, gt_boxes=box)
    assert summary["overall"]["pck05"] == 1 and summary["overall"]["rmse"] == pytest.approx(5)
    summary, _ = evaluate_poses(gt, pred, gt_boxes=box * 0.9)
    assert summary["overall"]["pck05"] == 0 and summary["overall"]["pck10"] == 1
    with pytest.raises(ValueError, match="gt_boxes"):
        evaluate_poses(gt, pred)


def test_duplicate_identity_in_a_frame_is_a_clear_error():
    gt = _scene(frames=1, birds=2)
    with pytest.raises(ValueError, match="frame 0"):
        align_by_identity(gt, np.array([[3, 3]]), np.array([3, 4]))
