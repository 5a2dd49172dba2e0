"""KeypointRCNN backend against upstream 3D-MuPPET's own inference path.

The reference below rebuilds, step by step, what upstream does with a checkpoint
(``Utils/Network_utils.py`` ``load_network``, ``ProcessImage`` in
``Inference/KPRCNN_3DInference.py``, the top-N selection of
``Evaluation/Eval_KPRCNN.py``), with torchvision and OpenCV calls only, on a
seeded random-weight model saved as ``Training/KPRCNN_train.py`` saves it.
"""

from __future__ import annotations

import time

import cv2
import numpy as np
import pytest
import torch
from torchvision import transforms
from torchvision.models import resnet50
from torchvision.models.detection import KeypointRCNN
from torchvision.models.detection.backbone_utils import _resnet_fpn_extractor
from torchvision.ops.misc import FrozenBatchNorm2d

from muppet3d_ros.core.keypoints import KEYPOINT_NAMES
from muppet3d_ros.models.base import WeightsError
from muppet3d_ros.models.factory import load_estimator
from muppet3d_ros.models.keypoint_rcnn import upstream_state_dict

# Upstream's Utils/PigeonMetaData.py PIGEON_KEYPOINT_NAMES: the checkpoint's output order.
UPSTREAM_NAMES = [
    "hd_beak",
    "hd_leftEye",
    "hd_rightEye",
    "hd_nose",
    "bp_leftShoulder",
    "bp_rightShoulder",
    "bp_topKeel",
    "bp_bottomKeel",
    "bp_tail",
]
WIDTH, HEIGHT = 160, 120
# Upstream runs at torchvision's 800/1333; the same setting on both sides keeps the
# small test images at their own size (4 s/image at full size on this CPU).
SIZE = dict(min_size=HEIGHT, max_size=WIDTH)
N_BIRDS = 3  # Eval_KPRCNN keeps the top len(Subjects) detections


def upstream_network() -> torch.nn.Module:
    """``keypointrcnn_resnet50_fpn(num_classes=2, num_keypoints=9, pretrained_backbone=True,
    trainable_backbone_layers=0)`` without the download: torchvision builds that backbone
    with frozen batch norm and no trainable layer."""
    backbone = _resnet_fpn_extractor(resnet50(weights=None, norm_layer=FrozenBatchNorm2d), 0)
    return KeypointRCNN(backbone, num_classes=2, num_keypoints=len(UPSTREAM_NAMES), **SIZE)


def upstream_predict(
    model: torch.nn.Module, path: str, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Boxes ``(n, 4)``, canonical-order keypoints ``(n, 9, 2)`` and scores, as upstream."""
    frame = cv2.imread(path)  # OpenCV: BGR, as cv2.VideoCapture.read
    image = cv2.cvtColor(frame, cv2.COLOR_BGR2RGB)
    image = transforms.ToTensor()(image)
    image = transforms.Normalize((0.5, 0.5, 0.5), (0.5, 0.5, 0.5))(image)
    with torch.inference_mode():
        result = model([image])[0]
    scores = result["scores"].numpy().tolist()
    top = sorted(range(len(scores)), key=lambda i: scores[i])[-n:]
    keep = [k for k in range(len(scores)) if k in top]
    boxes = result["boxes"].numpy()[keep]
    kp = result["keypoints"].numpy()[keep][..., :2]
    canonical = [UPSTREAM_NAMES.index(name) for name in KEYPOINT_NAMES]
    return boxes, kp[:, canonical], np.array(scores)[keep]


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory):
    """A seeded random upstream model, saved with ``torch.save(net.state_dict())``, and
    two BGR images on disk."""
    torch.manual_seed(0)
    model = upstream_network().eval()
    gen = torch.Generator().manual_seed(1)
    with torch.no_grad():
        # Non-trivial frozen statistics, so that loading them is tested too.
        for m in model.modules():
            if isinstance(m, FrozenBatchNorm2d):
                c = m.weight.numel()
                m.weight.mul_(0.9 + 0.2 * torch.rand(c, generator=gen))
                m.running_var.mul_(0.9 + 0.2 * torch.rand(c, generator=gen))
                m.running_mean.add_(0.02 * torch.randn(c, generator=gen))
    folder = tmp_path_factory.mktemp("krcnn")
    path = folder / "KPRCNN_3DPOP_Best.pt"
    torch.save(model.state_dict(), path)
    rng = np.random.default_rng(0)
    images = []
    for i in range(2):
        im = cv2.GaussianBlur(rng.integers(0, 256, (HEIGHT, WIDTH, 3), dtype=np.uint8), (5, 5), 0)
        cv2.rectangle(im, (30 + 40 * i, 20), (90 + 40 * i, 70), (30, 200, 90), -1)
        images.append(str(folder / f"frame{i}.png"))
        cv2.imwrite(images[-1], im)
    return model, path, images


@pytest.fixture(scope="module")
def reference(checkpoint):
    """Upstream's detections of each image, and its seconds per image."""
    model, _, images = checkpoint
    t0 = time.perf_counter()
    out = [upstream_predict(model, p, N_BIRDS) for p in images]
    return out, (time.perf_counter() - t0) / len(images)


def test_upstream_preset_gives_upstreams_top_detections(checkpoint, reference):
    _, path, images = checkpoint
    est = load_estimator(
        "keypoint_rcnn", path, device="cpu", preset="upstream", max_animals=N_BIRDS, **SIZE
    )
    assert est.score_threshold == 0.05
    dets = est.predict([cv2.imread(p) for p in images])  # both views in one forward pass
    worst = 0.0
    for det, (boxes, kp, scores) in zip(dets, reference[0], strict=True):
        assert len(det) == len(boxes) == N_BIRDS
        np.testing.assert_allclose(det.scores, scores, atol=1e-4)
        worst = max(
            worst, np.abs(det.boxes - boxes).max(), np.abs(det.keypoints[..., :2] - kp).max()
        )
    print(f"largest difference to upstream's path: {worst:.2e} px")
    assert worst < 1.0


def test_inputs_in_zero_one_change_the_top_boxes(checkpoint, reference):
    """Why the [-1, 1] input matters: the same weights fed [0, 1] find other boxes."""
    model, _, images = checkpoint
    image = transforms.ToTensor()(cv2.cvtColor(cv2.imread(images[0]), cv2.COLOR_BGR2RGB))
    with torch.inference_mode():
        unnormalised = model([image])[0]["boxes"][:N_BIRDS].numpy()
    assert np.abs(unnormalised - reference[0][0][0]).max() > 1.0


def test_tuned_preset_keeps_the_same_top_detections_faster(checkpoint, reference):
    _, path, images = checkpoint
    detections, upstream_s = reference
    # A cut between the reference's scores, so that it drops some of the top N.
    threshold = float(np.median(np.concatenate([s for _, _, s in detections])))
    tuned = load_estimator(
        "keypoint_rcnn",
        path,
        device="cpu",
        preset="tuned",
        score_threshold=threshold,
        max_animals=N_BIRDS,
        **SIZE,
    )
    t0 = time.perf_counter()
    fast = tuned.predict([cv2.imread(p) for p in images])
    tuned_s = (time.perf_counter() - t0) / len(images)
    print(f"KeypointRCNN {WIDTH}x{HEIGHT}: upstream {upstream_s:.2f} s/image, tuned {tuned_s:.2f}")
    kept = 0
    for det, (boxes, kp, scores) in zip(fast, detections, strict=True):
        above = scores >= threshold
        kept += int(above.sum())
        assert len(det) == above.sum()
        np.testing.assert_allclose(det.boxes, boxes[above], atol=1e-2)
        np.testing.assert_allclose(det.keypoints[..., :2], kp[above], atol=1e-2)
    assert 0 < kept < len(images) * N_BIRDS


def test_wrapped_and_data_parallel_checkpoints_load_too(checkpoint):
    model, _, _ = checkpoint
    plain = model.state_dict()
    assert "backbone.body.bn1.running_mean" in plain
    assert not any(k.endswith("num_batches_tracked") for k in plain)
    wrapped = {"model": {f"module.{k}": v for k, v in plain.items()}}
    state = upstream_state_dict(wrapped, "wrapped.pt")
    assert state.keys() == plain.keys()


def test_wrong_checkpoints_say_what_is_wrong(tmp_path):
    torch.save({"backbone.fc.weight": torch.zeros(2)}, tmp_path / "other.pth")
    with pytest.raises(WeightsError, match=r"other.pth.*does not fit KeypointRCNN"):
        load_estimator("keypoint_rcnn", tmp_path / "other.pth", device="cpu")
    torch.save([1, 2, 3], tmp_path / "list.pth")
    with pytest.raises(WeightsError, match="holds no KeypointRCNN state_dict"):
        load_estimator("keypoint_rcnn", tmp_path / "list.pth", device="cpu")
    with pytest.raises(WeightsError, match="ships no weights"):
        load_estimator("keypoint_rcnn", None)
