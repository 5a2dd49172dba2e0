"""Pose models for any skeleton: build and run for the mouse and the fly, checkpoints keep
their skeleton, the shipped pigeon model is unchanged, and names that do not fit are errors."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import numpy as np
import pytest
import torch
from pose_fixtures import synthetic_image

from muppet3d_ros.core import flip_test
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import PIGEON, SkeletonError, load_skeleton
from muppet3d_ros.models.base import WeightsError
from muppet3d_ros.models.coco import coco_skeleton, load_coco, write_coco
from muppet3d_ros.models.evaluate import pose_accuracy
from muppet3d_ros.models.factory import default_weights, load_estimator
from muppet3d_ros.models.fast_pose import encode_targets, load_fast_pose, pose_loss, save_fast_pose
from muppet3d_ros.models.fast_pose_net import STRIDE, FastPoseNet
from muppet3d_ros.models.keypoint_rcnn import build_keypoint_rcnn, save_upstream_checkpoint
from muppet3d_ros.models.labels import default_skeleton, load_labels
from muppet3d_ros.models.train_fast import Sample, augment

GOLDEN = Path(__file__).with_name("data") / "fast_pose_pigeon_golden.npz"
MOUSE = load_skeleton("mouse")
FLY = load_skeleton("fly")


def _animals(skeleton, n: int, rng: np.random.Generator, size=(256, 160)):
    """``n`` animals of random keypoints (all visible) and their boxes, inside ``size``."""
    w, h = size
    centre = rng.uniform([40, 40], [w - 40, h - 40], (n, 1, 2))
    xy = centre + rng.uniform(-25, 25, (n, skeleton.num_keypoints, 2))
    kp = np.concatenate([xy, np.full((n, skeleton.num_keypoints, 1), 2.0)], -1)
    boxes = np.concatenate([xy.min(1), xy.max(1)], -1)
    return boxes, kp


@pytest.mark.parametrize("skeleton", [MOUSE, FLY], ids=["mouse15", "fly38"])
def test_network_targets_and_loss_follow_the_skeleton(skeleton) -> None:
    torch.manual_seed(0)
    net = FastPoseNet(skeleton.num_keypoints, width=8)
    out = net(torch.randn(2, 3, 160, 256))
    k = skeleton.num_keypoints
    assert out["kp_heat"].shape == (2, k, 40, 64)
    assert out["kp_offset"].shape == out["kp_sub"].shape == (2, 2 * k, 40, 64)
    boxes, kp = _animals(skeleton, 2, np.random.default_rng(1))
    t = encode_targets(boxes, kp, (160 // STRIDE, 256 // STRIDE))
    assert t["kp_heat"].shape == (k, 40, 64) and t["reg"].shape == (4 + 2 * k, 40, 64)
    assert t["kp_heat"].max() > 0.99  # every keypoint has its peak
    tgt = {key: torch.from_numpy(np.stack([v, v])) for key, v in t.items()}
    assert torch.isfinite(pose_loss(out, tgt)["total"])
    # An image without animals still has the skeleton's number of channels.
    empty = encode_targets(np.zeros((0, 4)), np.zeros((0, k, 3)), (40, 64))
    assert empty["kp_heat"].shape == (k, 40, 64)


@pytest.mark.parametrize("skeleton", [MOUSE, FLY], ids=["mouse15", "fly38"])
def test_checkpoint_round_trip_keeps_the_skeleton(tmp_path, skeleton) -> None:
    torch.manual_seed(0)
    net = FastPoseNet(skeleton.num_keypoints, width=8)
    save_fast_pose(tmp_path / "w.pt", net, (256, 160), {"epoch": 3}, skeleton)
    loaded, ckpt = load_fast_pose(tmp_path / "w.pt")
    assert loaded.num_keypoints == skeleton.num_keypoints
    assert ckpt["skeleton"] == skeleton  # names, edges, pairs, parts, head and size
    est = load_estimator("fast", tmp_path / "w.pt", device="cpu", score_threshold=0.0)
    assert est.skeleton == skeleton and est.keypoint_names == skeleton.keypoints
    image, _, _ = synthetic_image(np.random.default_rng(0), 2, (256, 160))
    (det,) = est.predict([image])
    assert det.keypoints.shape[1:] == (skeleton.num_keypoints, 3)
    assert det.keypoint_names == skeleton.keypoints


def test_a_skeleton_in_another_order_reorders_the_output(tmp_path) -> None:
    torch.manual_seed(0)
    save_fast_pose(tmp_path / "w.pt", FastPoseNet(MOUSE.num_keypoints, 8), (256, 160), None, MOUSE)
    data = MOUSE.to_dict()
    data["keypoints"] = list(reversed(data["keypoints"]))
    (tmp_path / "reversed.yaml").write_text(json.dumps(data))
    image, _, _ = synthetic_image(np.random.default_rng(0), 2, (256, 160))
    common = dict(device="cpu", score_threshold=0.0, max_animals=3)
    (own,) = load_estimator("fast", tmp_path / "w.pt", **common).predict([image])
    est = load_estimator("fast", tmp_path / "w.pt", skeleton=tmp_path / "reversed.yaml", **common)
    (det,) = est.predict([image])
    assert det.keypoint_names == tuple(reversed(MOUSE.keypoints))
    np.testing.assert_array_equal(det.keypoints, own.keypoints[:, ::-1])


def test_keypoint_names_that_do_not_fit_are_errors(tmp_path) -> None:
    torch.manual_seed(0)
    save_fast_pose(
        tmp_path / "mouse.pt", FastPoseNet(MOUSE.num_keypoints, 8), (256, 160), None, MOUSE
    )
    with pytest.raises(WeightsError, match=r"mouse.pt.*not a permutation of skeleton 'fly'"):
        load_estimator("fast", tmp_path / "mouse.pt", device="cpu", skeleton="fly")
    with pytest.raises(WeightsError, match=r"fast_pose.pt.*missing: \['Nose'"):
        load_estimator("fast", default_weights("fast"), device="cpu", skeleton=MOUSE)
    with pytest.raises(SkeletonError, match="FastPoseNet has 9 keypoints but skeleton 'mouse'"):
        save_fast_pose(tmp_path / "x.pt", FastPoseNet(width=8), (256, 160), None, MOUSE)
    # A checkpoint whose stored skeleton and names disagree is refused, not guessed at.
    ckpt = torch.load(tmp_path / "mouse.pt", weights_only=True)
    ckpt["keypoint_names"] = list(reversed(ckpt["keypoint_names"]))
    torch.save(ckpt, tmp_path / "broken.pt")
    with pytest.raises(WeightsError, match=r"broken.pt.*stored skeleton .* and keypoint names"):
        load_fast_pose(tmp_path / "broken.pt")


def test_the_shipped_pigeon_model_gives_the_outputs_it_gave_before() -> None:
    """The golden file holds a simulator frame and the shipped model's detections of it as
    they were before the models took a skeleton (plain and with the flip test)."""
    golden = np.load(GOLDEN)
    for flip, tag in ((False, "plain"), (True, "flip")):
        est = load_estimator("fast", default_weights("fast"), device="cpu", flip_test=flip)
        assert est.skeleton == PIGEON
        (det,) = est.predict([golden["image"]])
        assert len(det) == len(golden[f"{tag}_boxes"]) > 0
        np.testing.assert_array_equal(det.boxes, golden[f"{tag}_boxes"])
        np.testing.assert_array_equal(det.scores, golden[f"{tag}_scores"])
        np.testing.assert_array_equal(det.keypoints, golden[f"{tag}_keypoints"])
        assert det.keypoint_names == PIGEON.keypoints


def test_flip_augmentation_and_flip_test_swap_the_skeletons_pairs() -> None:
    rng = np.random.default_rng(2)
    boxes, kp = _animals(MOUSE, 1, rng)
    left, right = MOUSE.index["Ear_L"], MOUSE.index["Ear_R"]
    nose = MOUSE.index["Nose"]
    mirrored_boxes, mirrored = flip_test.mirror_labels(boxes, kp, 256, MOUSE)
    np.testing.assert_allclose(mirrored[0, right, 0], 256 - kp[0, left, 0])
    np.testing.assert_allclose(mirrored[0, nose, 0], 256 - kp[0, nose, 0])
    again = flip_test.mirror_labels(mirrored_boxes, mirrored, 256, MOUSE)
    np.testing.assert_allclose(again[1], kp)
    with pytest.raises(SkeletonError, match="do not fit skeleton 'pigeon'"):
        flip_test.mirror_labels(boxes, kp, 256)
    # Training's flip: the dot drawn at the left ear is under the left ear's label, or,
    # in a mirrored sample, under the right ear's (a mirrored left ear looks like a right one).
    image = np.zeros((160, 256, 3), np.uint8)
    cv2.circle(image, tuple(int(v) for v in kp[0, left, :2]), 2, (255, 255, 255), -1)
    seen = []
    for seed in range(10):
        out = augment(Sample(image, boxes, kp), np.random.default_rng(seed), MOUSE)
        if len(out.boxes) == 0 or not (out.keypoints[0, :, 2] > 0).all():
            continue
        x, y = out.keypoints[0, :, :2].astype(int).T
        on_left = out.image[y[left], x[left]].max() > 100
        on_right = out.image[y[right], x[right]].max() > 100
        assert on_left != on_right
        seen.append(on_right)
    assert any(seen) and not all(seen)
    det = Detections(boxes, [0.9], kp, image_size=(256, 160), keypoint_names=MOUSE.keypoints)
    with pytest.raises(SkeletonError, match="cannot be unmirrored with skeleton 'pigeon'"):
        flip_test.unmirror(det, 256)
    back = flip_test.unmirror(flip_test.unmirror(det, 256, MOUSE), 256, MOUSE)
    np.testing.assert_allclose(back.keypoints, det.keypoints)


def test_crops_keep_labels_on_their_pixels() -> None:
    image = np.zeros((320, 512, 3), np.uint8)
    boxes, kp = _animals(MOUSE, 2, np.random.default_rng(4), (512, 320))
    for x, y in kp[..., :2].reshape(-1, 2):
        cv2.circle(image, (round(x), round(y)), 1, (255, 255, 255), -1)
    for seed in range(8):
        out = augment(Sample(image, boxes, kp), np.random.default_rng(seed), MOUSE, (128, 96))
        assert out.image.shape == (96, 128, 3) and len(out.boxes) >= 1
        inside = out.keypoints[..., 2] > 0
        assert inside.any()
        xy = out.keypoints[inside, :2]
        assert (xy >= 0).all() and (xy[:, 0] < 128).all() and (xy[:, 1] < 96).all()
        # Each label sits on (next to) a bright dot: the warp moved both alike.
        bright = np.argwhere(out.image.max(-1) > 100)[:, ::-1]
        d = np.linalg.norm(xy[:, None] - bright[None], axis=-1).min(1)
        assert np.median(d) < 2.0


def test_coco_files_carry_the_skeleton(tmp_path) -> None:
    boxes, kp = _animals(MOUSE, 2, np.random.default_rng(5))
    write_coco([("a.png", 256, 160, boxes, kp)], tmp_path / "mouse.json", MOUSE)
    coco = json.loads((tmp_path / "mouse.json").read_text())
    assert coco["categories"][0]["name"] == "mouse"
    assert coco["categories"][0]["keypoints"] == list(MOUSE.keypoints)
    declared = coco_skeleton(tmp_path / "mouse.json")
    assert declared.keypoints == MOUSE.keypoints and declared.edges == MOUSE.edges
    assert declared.flip_pairs == ()  # COCO does not say; the shipped file does
    assert default_skeleton(tmp_path / "mouse.json") == MOUSE
    (image,) = load_coco(tmp_path / "mouse.json", MOUSE)
    np.testing.assert_allclose(image.keypoints, kp, atol=1e-3)
    images, skeleton = load_labels(tmp_path / "mouse.json")
    assert skeleton == MOUSE and len(images) == 1
    with pytest.raises(SkeletonError, match=r"mouse.json.*not a permutation of skeleton 'pigeon'"):
        load_coco(tmp_path / "mouse.json")
    with pytest.raises(SkeletonError, match="an animal with 15 keypoints, but skeleton 'fly'"):
        write_coco([("a.png", 256, 160, boxes, kp)], tmp_path / "x.json", FLY)


def test_pck_per_keypoint_follows_the_predictions_names() -> None:
    boxes, kp = _animals(MOUSE, 1, np.random.default_rng(6))
    pred = kp.copy()
    pred[0, MOUSE.index["TailTip"], 0] += 50.0
    det = Detections(boxes, [0.9], pred, keypoint_names=MOUSE.keypoints)
    acc = pose_accuracy([det], [boxes], [kp])
    assert acc["pck10/TailTip"] == 0.0 and acc["pck10/Nose"] == 1.0
    assert acc["pck10"] == pytest.approx(14 / 15)
    with pytest.raises(SkeletonError, match="has 9 keypoints, the predictions 15"):
        pose_accuracy([det], [boxes], [np.zeros((1, 9, 3))])


def test_keypoint_rcnn_for_another_skeleton(tmp_path) -> None:
    torch.manual_seed(0)
    save_upstream_checkpoint(build_keypoint_rcnn(MOUSE.num_keypoints), tmp_path / "kp.pth")
    small = dict(device="cpu", min_size=120, max_size=160, score_threshold=0.0, max_animals=2)
    est = load_estimator("keypoint_rcnn", tmp_path / "kp.pth", skeleton="mouse", **small)
    assert est.keypoint_names == MOUSE.keypoints  # a lab's own checkpoint: the skeleton's order
    image = np.random.default_rng(0).integers(0, 256, (120, 160, 3), dtype=np.uint8)
    (det,) = est.predict([image])
    assert det.keypoints.shape[1:] == (15, 3) and det.keypoint_names == MOUSE.keypoints
    with pytest.raises(WeightsError, match=r"kp.pth.*does not fit KeypointRCNN .*9 keypoints"):
        load_estimator("keypoint_rcnn", tmp_path / "kp.pth", **small)
