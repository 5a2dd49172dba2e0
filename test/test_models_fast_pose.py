"""FastPoseNet: targets decode back to the truth, augmentation keeps labels right, training runs."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import torch
from pose_fixtures import COLOURS, synthetic_image

from muppet3d_ros.core.keypoints import FLIP_PAIRS, KEYPOINT_NAMES
from muppet3d_ros.models.base import WeightsError
from muppet3d_ros.models.coco import load_coco, write_coco
from muppet3d_ros.models.evaluate import pose_accuracy
from muppet3d_ros.models.factory import load_estimator
from muppet3d_ros.models.fast_pose import decode, encode_targets, save_fast_pose
from muppet3d_ros.models.fast_pose_net import STRIDE, FastPoseNet, for_inference
from muppet3d_ros.models.train_fast import Sample, augment, train


def _perfect_outputs(t: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    """Network outputs that equal the targets (heatmaps as logits)."""

    def logit(p: np.ndarray) -> torch.Tensor:
        return torch.logit(torch.from_numpy(p).clamp(1e-4, 1 - 1e-4))[None]

    reg = torch.from_numpy(t["reg"])[None]
    return {
        "center": logit(t["center"]),
        "center_offset": reg[:, 0:2],
        "size": reg[:, 2:4],
        "kp_offset": reg[:, 4:],
        "kp_heat": logit(t["kp_heat"]),
        "kp_sub": torch.from_numpy(t["kp_sub"])[None],
    }


def test_targets_decode_back_to_the_truth():
    rng = np.random.default_rng(3)
    _, boxes, kps = synthetic_image(rng, 3, (384, 224))
    t = encode_targets(boxes, kps, (224 // STRIDE, 384 // STRIDE))
    scores, dec_boxes, dec_kps = decode(_perfect_outputs(t), max_animals=5)
    assert scores[0, :3].min() > 0.99 and scores[0, 3:].max() < 0.01
    dec_boxes, dec_kps = dec_boxes[0, :3].numpy() * STRIDE, dec_kps[0, :3].numpy()
    # Match decoded animals to the truth by box centre.
    centre = (boxes[:, :2] + boxes[:, 2:]) / 2
    dec_centre = (dec_boxes[:, :2] + dec_boxes[:, 2:]) / 2
    order = np.argmin(np.linalg.norm(centre[:, None] - dec_centre[None], axis=-1), axis=1)
    np.testing.assert_allclose(dec_boxes[order], boxes, atol=1e-3)
    np.testing.assert_allclose(dec_kps[order, :, :2] * STRIDE, kps[..., :2], atol=1e-3)
    assert (dec_kps[..., 2] > 0.99).all()  # every keypoint snapped to its heatmap peak


def test_occluded_keypoints_train_regression_not_heatmap():
    boxes = np.array([[40.0, 40.0, 120.0, 100.0]])
    kps = np.zeros((1, 9, 3))
    kps[0, :, :2] = [60.0, 70.0]
    kps[0, :, 2] = 1  # all occluded
    t = encode_targets(boxes, kps, (56, 96))
    assert t["kp_heat"].max() == 0
    assert t["reg_mask"][4:].sum() == 18


def test_flip_augmentation_swaps_left_and_right():
    rng = np.random.default_rng(0)
    image, boxes, kps = synthetic_image(rng, 1, (384, 224))
    sample = Sample(image, boxes, kps)
    flipped_seen = unflipped_seen = 0
    for seed in range(12):
        out = augment(sample, np.random.default_rng(seed))
        if len(out.boxes) == 0:
            continue
        # Undo the photometric change by comparing colour direction, not value.
        kp = out.keypoints[0]
        left, right = FLIP_PAIRS[0]
        px = [out.image[int(kp[k, 1]), int(kp[k, 0])].astype(float) for k in (left, right)]
        ref = COLOURS[[left, right]].astype(float)
        same = sum(
            np.linalg.norm(p / max(p.max(), 1) - r / 255) for p, r in zip(px, ref, strict=True)
        )
        swapped = sum(
            np.linalg.norm(p / max(p.max(), 1) - r / 255)
            for p, r in zip(px, ref[::-1], strict=True)
        )
        # The box stays around the keypoints whatever the transform.
        assert (kp[:, 0] >= out.boxes[0, 0] - 1).all() and (kp[:, 0] <= out.boxes[0, 2] + 1).all()
        if swapped < same:
            flipped_seen += 1
        else:
            unflipped_seen += 1
    # Left/right labels follow a flip: the dot drawn as the left eye is labelled the right eye.
    assert flipped_seen > 0 and unflipped_seen > 0


def _write_dataset(root, n_images: int, seed: int):
    rng = np.random.default_rng(seed)
    records = []
    (root / "images").mkdir(parents=True, exist_ok=True)
    for i in range(n_images):
        image, boxes, kps = synthetic_image(rng, int(rng.integers(1, 4)), (384, 224))
        name = f"{i:04d}.png"
        cv2.imwrite(str(root / "images" / name), image)
        records.append((name, 384, 224, boxes, kps))
    write_coco(records, root / "train.json")
    return records


def test_coco_round_trip_maps_keypoint_order(tmp_path):
    records = _write_dataset(tmp_path, 2, seed=1)
    images = load_coco(tmp_path)
    assert len(images) == 2 and images[0].path.exists()
    np.testing.assert_allclose(images[0].boxes, records[0][3], atol=1e-2)
    np.testing.assert_allclose(images[0].keypoints, records[0][4], atol=1e-2)
    # A file declaring another keypoint order is mapped to the canonical one.
    import json

    coco = json.loads((tmp_path / "train.json").read_text())
    perm = [8, 7, 6, 5, 4, 3, 2, 1, 0]
    coco["categories"][0]["keypoints"] = [KEYPOINT_NAMES[p] for p in perm]
    for ann in coco["annotations"]:
        kp = np.array(ann["keypoints"]).reshape(9, 3)
        ann["keypoints"] = kp[perm].ravel().tolist()
    (tmp_path / "train.json").write_text(json.dumps(coco))
    np.testing.assert_allclose(load_coco(tmp_path)[0].keypoints, records[0][4], atol=1e-2)


def test_pck_definitions():
    from muppet3d_ros.core.detections import Detections

    boxes = np.array([[0.0, 0.0, 100.0, 50.0]])  # larger side 100 px
    kps = np.zeros((1, 9, 3))
    kps[0, :, 0] = np.arange(9) * 10
    kps[0, :, 2] = 1
    pred = kps.copy()
    pred[0, :, 0] += np.array([0, 1, 2, 4, 6, 8, 9, 12, 20])
    det = Detections(boxes, [0.9], pred)
    acc = pose_accuracy([det], [boxes], [kps])
    assert acc["pck05"] == pytest.approx(4 / 9)  # errors <= 5 px
    assert acc["pck10"] == pytest.approx(7 / 9)  # errors <= 10 px
    assert acc["median_px"] == pytest.approx(6.0)
    # Per keypoint: the first seven are within 10 px, the last two are not.
    assert [acc[f"pck10/{n}"] for n in KEYPOINT_NAMES] == [1.0] * 7 + [0.0] * 2
    # A missed animal counts its keypoints as wrong.
    acc = pose_accuracy([Detections.empty()], [boxes], [kps])
    assert acc["pck10"] == 0 and acc["recall"] == 0


def test_training_learns_and_keeps_the_best_checkpoint(tmp_path):
    torch.set_num_threads(2)
    _write_dataset(tmp_path / "data", 8, seed=2)
    images = load_coco(tmp_path / "data")
    lines: list[str] = []
    summary = train(
        images,
        tmp_path / "run",
        epochs=4,
        batch_size=2,
        lr=5e-3,
        width=8,
        input_size=(256, 160),
        val_fraction=0.25,
        log=lines.append,
    )
    assert (tmp_path / "run" / "best.pt").exists() and (tmp_path / "run" / "last.pt").exists()
    val = [float(line.split("val loss ")[1].split()[0]) for line in lines if "val loss" in line]
    assert len(val) == 4 and min(val[1:]) < val[0]
    assert any("img/s" in line and "left" in line for line in lines)
    est = load_estimator(
        "fast", summary["best_path"], device="cpu", score_threshold=0.0, max_animals=4
    )
    (det,) = est.predict([cv2.imread(str(images[0].path))])
    assert det.keypoints.shape == (4, 9, 3) and det.image_size == (384, 224)


def test_inference_folding_keeps_the_trained_function():
    torch.manual_seed(0)
    net = FastPoseNet(width=16)
    # Batch norms with learned statistics, as after training, not the identity of a fresh one.
    for m in net.modules():
        if isinstance(m, torch.nn.BatchNorm2d):
            m.running_mean.uniform_(-0.5, 0.5)
            m.running_var.uniform_(0.5, 2.0)
            m.weight.data.uniform_(0.5, 1.5)
            m.bias.data.uniform_(-0.2, 0.2)
    x = torch.randn(2, 3, 64, 96)
    with torch.inference_mode():
        want = net.eval()(x)
        folded = for_inference(net)
        got = folded(x)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in folded.modules())
    for key, value in want.items():
        torch.testing.assert_close(got[key], value, atol=1e-4, rtol=1e-4)


def test_estimator_batches_and_scales_back_to_image_pixels(tmp_path):
    torch.manual_seed(0)
    net = FastPoseNet(width=8)
    save_fast_pose(tmp_path / "w.pt", net, (384, 224))
    est = load_estimator(
        "fast", tmp_path / "w.pt", device="cpu", score_threshold=0.0, max_animals=3
    )
    rng = np.random.default_rng(0)
    small, _, _ = synthetic_image(rng, 2, (384, 224))
    big = cv2.resize(small, (768, 448), interpolation=cv2.INTER_NEAREST)
    d_small, d_big = est.predict([small, big])
    assert d_big.image_size == (768, 448)
    # Same content at twice the size: same detections at twice the coordinates.
    np.testing.assert_allclose(d_big.boxes, 2 * d_small.boxes, rtol=0.05, atol=8)


def test_missing_and_corrupt_weights_name_the_file(tmp_path):
    with pytest.raises(WeightsError, match=r"nope.pt.*does not exist"):
        load_estimator("fast", tmp_path / "nope.pt")
    bad = tmp_path / "bad.pt"
    bad.write_bytes(b"not a checkpoint")
    with pytest.raises(WeightsError, match=r"bad.pt.*is corrupt"):
        load_estimator("fast", bad)
    torch.save({"something": torch.zeros(1)}, tmp_path / "other.pt")
    with pytest.raises(WeightsError, match="not a fast pose checkpoint"):
        load_estimator("fast", tmp_path / "other.pt")
    with pytest.raises(ValueError, match="unknown pose model"):
        load_estimator("yolo", bad)


def test_interrupted_training_keeps_the_best_checkpoint(tmp_path):
    _write_dataset(tmp_path / "data", 3, seed=4)
    images = load_coco(tmp_path / "data")

    def log(line: str) -> None:
        if line.startswith("epoch 1:"):
            raise KeyboardInterrupt  # Ctrl-C right after the first epoch was saved

    summary = train(
        images, tmp_path / "run", epochs=5, batch_size=2, width=8, input_size=(256, 160), log=log
    )
    assert summary["interrupted"] and summary["epoch"] == 1
    est = load_estimator("fast", tmp_path / "run" / "best.pt", device="cpu")
    assert est.meta["epoch"] == 1 and est.input_size == (256, 160)


def test_training_starts_from_init_weights_and_rejects_another_width(tmp_path):
    _write_dataset(tmp_path / "data", 3, seed=5)
    images = load_coco(tmp_path / "data")
    torch.manual_seed(7)
    start = FastPoseNet(width=8)
    save_fast_pose(tmp_path / "start.pt", start, (256, 160))
    run = dict(epochs=1, batch_size=2, input_size=(256, 160), val_fraction=0.34, log=lambda _: None)
    # A learning rate too small to move the weights: the run ends where it started.
    train(images, tmp_path / "a", lr=1e-9, width=8, init=tmp_path / "start.pt", **run)
    train(images, tmp_path / "b", lr=1e-9, width=8, **run)
    ckpt = torch.load(tmp_path / "start.pt", weights_only=True)["state_dict"]
    with_init = torch.load(tmp_path / "a" / "last.pt", weights_only=True)["state_dict"]
    without = torch.load(tmp_path / "b" / "last.pt", weights_only=True)["state_dict"]
    names = [name for name, _ in start.named_parameters()]  # BN running stats do move
    assert all(torch.equal(with_init[n], ckpt[n]) for n in names)
    assert not all(torch.equal(without[n], ckpt[n]) for n in names)
    with pytest.raises(WeightsError, match=r"start.pt.*width 8.*trains width 4.*--width 8"):
        train(images, tmp_path / "c", lr=1e-3, width=4, init=tmp_path / "start.pt", **run)
    with pytest.raises(WeightsError, match="does not exist"):
        train(images, tmp_path / "d", width=8, init=tmp_path / "nope.pt", **run)
