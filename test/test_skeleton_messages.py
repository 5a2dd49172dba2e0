"""Messages and pictures for any skeleton: detections reordered by the names they carry,
mismatches rejected, poses and markers with the skeleton's names, edges and size."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from std_msgs.msg import Header

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import PIGEON, load_skeleton
from muppet3d_ros.draw import draw_detections
from muppet3d_ros.messages import (
    KEYPOINT_NAMES_MISMATCH,
    STRUCTURE,
    detections_from_msg,
    in_skeleton_order,
)
from muppet3d_ros.msg import Detection2D, Detection2DArray, Keypoint2D
from muppet3d_ros.nodes.convert import detections_to_msg
from muppet3d_ros.nodes.fusion_msgs import markers_to_msg, poses_to_msg

MOUSE = load_skeleton("mouse")
RNG = np.random.default_rng(7)


def _message(names, keypoints: np.ndarray) -> Detection2DArray:
    msg = Detection2DArray(camera_name="top", image_width=1280, image_height=1024)
    msg.keypoint_names = list(names)
    msg.detections = [
        Detection2D(
            x1=0.0,
            y1=0.0,
            x2=100.0,
            y2=100.0,
            score=0.9,
            keypoints=[Keypoint2D(x=float(x), y=float(y), confidence=float(c)) for x, y, c in kp],
            track_id=4,
            track_confirmed=True,
        )
        for kp in keypoints
    ]
    return msg


def test_a_message_in_another_order_comes_out_in_the_skeletons_order() -> None:
    shuffled = RNG.permutation(MOUSE.num_keypoints)
    names = [MOUSE.keypoints[i] for i in shuffled]
    kp = RNG.uniform(0, 100, (2, MOUSE.num_keypoints, 3)).astype(np.float32)
    kp[..., 2] = RNG.uniform(0, 1, kp.shape[:2])
    det, problems = detections_from_msg(_message(names, kp), MOUSE)
    assert problems == []
    assert det.keypoint_names == MOUSE.keypoints
    expected = np.empty_like(kp)
    expected[:, shuffled] = kp
    np.testing.assert_array_equal(det.keypoints, expected)
    # and back: a message of the skeleton's names and order
    back = detections_to_msg(det, Header())
    assert list(back.keypoint_names) == list(MOUSE.keypoints)


def test_names_of_another_skeleton_are_one_counted_rejection_naming_both() -> None:
    kp = np.zeros((3, PIGEON.num_keypoints, 3))
    det, problems = detections_from_msg(_message(PIGEON.keypoints, kp), MOUSE)
    assert len(det) == 0 and det.keypoints.shape == (0, MOUSE.num_keypoints, 3)
    (problem,) = problems
    assert problem.reason == KEYPOINT_NAMES_MISMATCH and problem.detections == 3
    assert "hd_beak" in problem.text and "'mouse'" in problem.text and "skeleton" in problem.text
    # An empty message of the wrong names is told too (nothing is lost, the publisher is wrong).
    _, problems = detections_from_msg(_message(PIGEON.keypoints, kp[:0]), MOUSE)
    assert [(p.reason, p.detections) for p in problems] == [(KEYPOINT_NAMES_MISMATCH, 0)]
    # A wrong count in one detection is a structure problem of that detection only.
    good = np.zeros((1, MOUSE.num_keypoints, 3))
    msg = _message(MOUSE.keypoints, good)
    msg.detections.append(_message(MOUSE.keypoints[:5], np.zeros((1, 5, 3))).detections[0])
    det, problems = detections_from_msg(msg, MOUSE)
    assert len(det) == 1 and [p.reason for p in problems] == [STRUCTURE]


def test_in_process_handover_is_reordered_or_rejected_like_a_message() -> None:
    shuffled = RNG.permutation(MOUSE.num_keypoints)
    kp = RNG.uniform(0, 100, (1, MOUSE.num_keypoints, 3))
    det = Detections(
        np.array([[0.0, 0, 10, 10]]),
        np.ones(1),
        kp[:, shuffled],
        keypoint_names=tuple(MOUSE.keypoints[i] for i in shuffled),
    )
    out, problem = in_skeleton_order(det, MOUSE)
    assert problem is None
    np.testing.assert_array_equal(out.keypoints, kp)
    same, problem = in_skeleton_order(out, MOUSE)
    assert same is out and problem is None
    pigeon = Detections(np.array([[0.0, 0, 10, 10]]), np.ones(1), np.zeros((1, 9, 3)))
    out, problem = in_skeleton_order(pigeon, MOUSE)
    assert len(out) == 0 and out.keypoint_names == MOUSE.keypoints
    assert problem.reason == KEYPOINT_NAMES_MISMATCH and problem.detections == 1


class _Output:
    """A FusionOutput's fields: two mice, the second without its tail tip."""

    stamp_ns = 5_000_000_000
    ids = np.array([3, 7])
    state = np.array([1, 2], dtype=np.uint8)
    keypoints = RNG.uniform(0, 0.1, (2, MOUSE.num_keypoints, 3))
    keypoints[1, MOUSE.index["TailTip"]] = np.nan
    confidence = np.ones((2, MOUSE.num_keypoints))
    num_views = np.full((2, MOUSE.num_keypoints), 3)
    reproj_error = np.array([1.0, np.nan])


def test_poses_and_markers_carry_the_skeletons_names_edges_and_size() -> None:
    out = _Output()
    poses = poses_to_msg(out, "world", ["back", "mid"], MOUSE)
    assert list(poses.keypoint_names) == list(MOUSE.keypoints)
    assert all(len(a.keypoints) == MOUSE.num_keypoints for a in poses.animals)
    markers = {(m.ns, m.id): m for m in markers_to_msg(out, "world", skeleton=MOUSE).markers}
    with_tail = sum(MOUSE.index["TailTip"] in edge for edge in MOUSE.edges)
    assert len(markers[("skeleton", 3)].points) == 2 * len(MOUSE.edges)
    assert len(markers[("skeleton", 7)].points) == 2 * (len(MOUSE.edges) - with_tail)
    # A mouse is a third of a pigeon: so are its spheres (0.02 m for a pigeon).
    assert markers[("keypoints", 3)].scale.x == pytest.approx(0.02 * MOUSE.scale)
    assert MOUSE.scale == pytest.approx(1 / 3)


def test_pigeon_markers_are_unchanged_by_the_default() -> None:
    out = _Output()
    out.keypoints = RNG.uniform(0, 0.3, (2, PIGEON.num_keypoints, 3))
    assert markers_to_msg(out, "world") == markers_to_msg(out, "world", skeleton=PIGEON)
    spheres = next(m for m in markers_to_msg(out, "world").markers if m.ns == "keypoints")
    assert spheres.scale.x == pytest.approx(0.02)


def test_pictures_draw_the_skeletons_edges() -> None:
    image = np.zeros((200, 200, 3), np.uint8)
    kp = np.full((1, MOUSE.num_keypoints, 3), np.nan)
    nose, head = MOUSE.index["Nose"], MOUSE.index["Head"]
    kp[0, nose], kp[0, head] = (20.0, 100.0, 1.0), (180.0, 100.0, 1.0)
    det = Detections(
        np.array([[10.0, 90, 190, 110]]), np.ones(1), kp, keypoint_names=MOUSE.keypoints
    )
    drawn = draw_detections(image, det, MOUSE)
    assert drawn[100, 60:140].any(axis=1).all()  # the Head-Nose edge, between the two dots
    assert not draw_detections(image, det, PIGEON)[100, 60:140].any()  # no pigeon edge there


def test_contact_sheet_of_another_skeleton_says_to_pass_it() -> None:
    from muppet3d_ros.bag.reader import BagError
    from muppet3d_ros.tools.contact_sheet import contact_sheet

    with pytest.raises(BagError, match=r"not a permutation of skeleton 'mouse'.*pass --skeleton"):
        contact_sheet(Path("bags/sample/bag"), 0, MOUSE)
