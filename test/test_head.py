"""Head pose of a bird from its 3D keypoints (what the example VR consumer publishes)."""

from __future__ import annotations

import numpy as np
from hypothesis import given
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from muppet3d_ros.core.head import head_pose, rotation_to_quaternion
from muppet3d_ros.core.keypoints import BEAK, INDEX, LEFT_EYE, NOSE, RIGHT_EYE


def bird_facing(yaw: float) -> np.ndarray:
    kp = np.full((9, 3), np.nan)
    c, s = np.cos(yaw), np.sin(yaw)
    fwd, left = np.array([c, s, 0.0]), np.array([-s, c, 0.0])
    base = np.array([1.0, 0.5, 0.1])
    kp[NOSE] = base
    kp[BEAK] = base + 0.03 * fwd
    kp[LEFT_EYE] = base - 0.005 * fwd + 0.012 * left + [0, 0, 0.005]
    kp[RIGHT_EYE] = base - 0.005 * fwd - 0.012 * left + [0, 0, 0.005]
    kp[INDEX["bp_tail"]] = base - 0.3 * fwd
    return kp


def test_forward_axis_and_quaternion_of_a_bird_facing_north_west() -> None:
    yaw = np.deg2rad(135)
    head = head_pose(bird_facing(yaw))
    assert head is not None
    np.testing.assert_allclose(head.forward, [np.cos(yaw), np.sin(yaw), 0.0], atol=1e-12)
    # A pure yaw: quaternion (0, 0, sin(yaw/2), cos(yaw/2)).
    np.testing.assert_allclose(head.quaternion, [0, 0, np.sin(yaw / 2), np.cos(yaw / 2)], atol=1e-9)
    np.testing.assert_allclose(head.rotation.T @ head.rotation, np.eye(3), atol=1e-12)


def test_missing_eyes_keep_the_head_level_and_missing_beak_gives_none() -> None:
    kp = bird_facing(0.3)
    kp[[LEFT_EYE, RIGHT_EYE]] = np.nan
    head = head_pose(kp)
    assert head is not None and abs(head.rotation[2, 1]) < 1e-12  # left axis horizontal
    kp[BEAK] = np.nan
    assert head_pose(kp) is None


@given(st.floats(-np.pi, np.pi), st.floats(-1.4, 1.4), st.floats(-np.pi, np.pi))
def test_quaternion_reproduces_any_rotation(yaw: float, pitch: float, roll: float) -> None:
    cy, sy, cp, sp, cr, sr = (
        np.cos(yaw),
        np.sin(yaw),
        np.cos(pitch),
        np.sin(pitch),
        np.cos(roll),
        np.sin(roll),
    )
    R = (
        np.array([[cy, -sy, 0], [sy, cy, 0], [0, 0, 1]])
        @ np.array([[cp, 0, sp], [0, 1, 0], [-sp, 0, cp]])
        @ np.array([[1, 0, 0], [0, cr, -sr], [0, sr, cr]])
    )
    x, y, z, w = rotation_to_quaternion(R)
    back = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    np.testing.assert_allclose(back, R, atol=1e-9)


@given(arrays(np.float64, (9, 3), elements=st.floats(allow_nan=True, allow_infinity=True)))
def test_arbitrary_keypoints_never_raise(kp: np.ndarray) -> None:
    head = head_pose(kp)
    assert head is None or np.isfinite(head.quaternion).all()
