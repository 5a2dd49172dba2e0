"""Skeleton files: the shipped layouts load, round-trip and say what is wrong with a bad one."""

from __future__ import annotations

import h5py
import numpy as np
import pytest
import yaml
from realdata import REALDATA

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import (
    FLIP_INDEX,
    KEYPOINT_NAMES,
    PIGEON,
    SKELETON,
    SkeletonError,
    load_skeleton,
    shipped_skeletons,
    skeleton_from_dict,
)


def test_shipped_skeletons_load_and_round_trip():
    assert {"pigeon", "mouse", "fly", "human"} <= set(shipped_skeletons())
    sizes = {"pigeon": 9, "mouse": 15, "fly": 38, "human": 17}
    for name, k in sizes.items():
        sk = load_skeleton(name)
        assert sk.num_keypoints == k
        assert skeleton_from_dict(sk.to_dict()) == sk
        # Mirroring twice is the identity; each pair swaps left and right.
        flip = np.array(sk.flip_index)
        assert (flip[flip] == np.arange(k)).all()


def test_the_pigeon_is_3d_pop_as_before():
    assert KEYPOINT_NAMES == (
        "hd_beak",
        "hd_nose",
        "hd_leftEye",
        "hd_rightEye",
        "bp_leftShoulder",
        "bp_rightShoulder",
        "bp_topKeel",
        "bp_bottomKeel",
        "bp_tail",
    )
    assert FLIP_INDEX == (0, 1, 3, 2, 5, 4, 6, 7, 8)
    assert len(SKELETON) == 11 and (0, 1) in SKELETON and (7, 8) in SKELETON
    # Head (4 keypoints) and body (5): 6 + 10 bones.
    assert PIGEON.bones.shape == (16, 2)
    assert PIGEON.keypoints[PIGEON.anchor] == "bp_bottomKeel"
    assert PIGEON.scale == 1.0


def test_mouse_file_matches_the_sleap_labels_of_mouse_4cam():
    path = REALDATA / "mouse-4cam" / "back" / "minimal_back_proofread.analysis.h5"
    with h5py.File(path) as f:
        names = tuple(n.decode() for n in f["node_names"])
        edges = {tuple(e.decode() for e in pair) for pair in f["edge_names"]}
    mouse = load_skeleton("mouse")
    assert mouse.keypoints == names
    assert {(names[a], names[b]) for a, b in mouse.edges} == edges


def test_a_skeleton_from_a_lab_file(tmp_path):
    doc = {
        "name": "zebrafish",
        "keypoints": ["head", "trunk", "tail"],
        "edges": [["head", "trunk"], ["trunk", "tail"]],
        "anchor": "trunk",
        "size": {"body_length_m": 0.004, "min_body_m": 0.001, "max_body_m": 0.01},
    }
    path = tmp_path / "fish.yaml"
    path.write_text(yaml.safe_dump(doc))
    fish = load_skeleton(path)
    assert fish.anchor == 1 and fish.head is None and fish.bones.shape == (0, 2)
    assert fish.scale == pytest.approx(0.004 / 0.3)


@pytest.mark.parametrize(
    ("doc", "match"),
    [
        ({"keypoints": ["a", "a"]}, "appear twice"),
        ({"keypoints": ["a", "b"], "edges": [["a", "c"]]}, "edges names 'c'"),
        ({"keypoints": ["a", "b"], "flip_pairs": [["a"]]}, "is not a pair"),
        ({"keypoints": ["a"], "size": {"min_body_m": 1.0, "max_body_m": 0.5}}, "size must"),
        ({"name": "x"}, "no 'keypoints'"),
    ],
)
def test_bad_skeleton_files_say_what_is_wrong(doc, match):
    with pytest.raises(SkeletonError, match=match):
        skeleton_from_dict(doc, "lab.yaml")


def test_unknown_skeleton_names_the_shipped_ones():
    with pytest.raises(SkeletonError, match="neither a shipped one"):
        load_skeleton("no-such-animal")


def test_detections_are_reordered_by_name_to_the_skeleton():
    mouse = load_skeleton("mouse")
    order = list(reversed(mouse.keypoints))
    kp = np.zeros((1, mouse.num_keypoints, 3))
    kp[0, :, 0] = np.arange(mouse.num_keypoints)  # x = position in the view's order
    det = Detections([[0, 0, 1, 1]], [1.0], kp, keypoint_names=tuple(order))
    out = det.reordered(mouse)
    assert out.keypoint_names == mouse.keypoints
    assert out.keypoints[0, :, 0].tolist() == [order.index(n) for n in mouse.keypoints]
    with pytest.raises(SkeletonError, match="not a permutation"):
        det.reordered(PIGEON)
