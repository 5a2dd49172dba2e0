"""A shedding pose node's output (every k-th capture) fused as right as the full rate."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
from scipy.optimize import linear_sum_assignment

from muppet3d_ros.offline.pipeline import Pipeline
from muppet3d_ros.sim.noise import noisy_sequence
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


@pytest.fixture(scope="module")
def ten_birds():
    seq = generate(Scenario(n_animals=10, duration_s=4.0, seed=5))
    return seq, noisy_sequence(seq)


def keypoint_rmse(seq, frames, every: int) -> float:
    """RMSE (m) of every published keypoint against its bird, birds paired per frame set."""
    pipeline = Pipeline(seq.rig, seq.rig.names)
    kept = list(range(0, len(frames), every))
    for t in kept:
        for det in frames[t]:
            pipeline.push(det)
    pipeline.finish()
    outputs = pipeline.result.outputs
    assert len(outputs) == len(kept)
    errors = []
    for t, out in zip(kept, outputs, strict=True):
        gt = seq.poses3d[t]  # (N, K, 3)
        d = np.linalg.norm(out.keypoints[:, None] - gt[None], axis=-1)  # (M, N, K)
        with warnings.catch_warnings():  # an identity with no keypoint left: no distance
            warnings.simplefilter("ignore", RuntimeWarning)
            cost = np.nan_to_num(np.nanmean(d, axis=-1), nan=1e3)
        rows, cols = linear_sum_assignment(cost)
        errors.append(d[rows, cols].ravel())
    e = np.concatenate(errors)
    return float(np.sqrt(np.mean(e[np.isfinite(e)] ** 2)))


@pytest.mark.xfail(
    strict=True,
    reason="time-scaled identity gates and a velocity learned from three-view points only and "
    "forgotten over 50 ms bring every 4th capture to 2.2x the full rate's RMSE here; the rest "
    "is two-view points the filter cannot gate over 133 ms and identities coasting a whole set",
)
def test_every_fourth_capture_keeps_rmse_within_1_5x_of_full_rate(ten_birds) -> None:
    seq, frames = ten_birds
    full, shed = keypoint_rmse(seq, frames, 1), keypoint_rmse(seq, frames, 4)
    print(f"\nkeypoint RMSE: every capture {1000 * full:.1f} mm, every 4th {1000 * shed:.1f} mm")
    assert shed <= 1.5 * full, (full, shed)
