"""KeypointRCNN backend: upstream checkpoints load strictly, keypoints map, tuned preset agrees."""

from __future__ import annotations

import time

import numpy as np
import pytest
import torch

from muppet3d_ros.core.keypoints import INDEX, UPSTREAM_KEYPOINTRCNN_ORDER
from muppet3d_ros.models.base import WeightsError, load_estimator
from muppet3d_ros.models.keypoint_rcnn import build_keypoint_rcnn, upstream_state_dict

SIZE = dict(min_size=128, max_size=192)  # test images are 128x192: no resizing
SCORE = 0.3  # a seeded random model scores around 0.5: enough detections to compare


@pytest.fixture(scope="module")
def upstream(tmp_path_factory):
    """A seeded random model saved as upstream training does (DataParallel, {'model': ...})."""
    torch.manual_seed(0)
    model = build_keypoint_rcnn(**SIZE, box_score_thresh=SCORE, box_detections_per_img=5).eval()
    path = tmp_path_factory.mktemp("krcnn") / "upstream.pth"
    torch.save({"model": {f"module.{k}": v for k, v in model.state_dict().items()}}, path)
    rng = np.random.default_rng(0)
    images = [rng.integers(0, 256, (128, 192, 3), dtype=np.uint8) for _ in range(2)]
    return model, path, images


def test_upstream_layout_has_frozen_batch_norm_and_loads_strictly(upstream):
    model, path, images = upstream
    state = upstream_state_dict(torch.load(path, weights_only=True), path)
    assert "backbone.body.bn1.running_mean" in state
    assert not any(k.endswith("num_batches_tracked") for k in state)
    # The tuned preset has the saved model's own settings (5 detections above SCORE).
    est = load_estimator(
        "keypoint_rcnn",
        path,
        device="cpu",
        preset="tuned",
        score_threshold=SCORE,
        max_animals=5,
        **SIZE,
    )
    x = [torch.from_numpy(im[:, :, ::-1].transpose(2, 0, 1).copy()).float() / 255 for im in images]
    with torch.inference_mode():
        ref = model(x)
    dets = est.predict(images)
    for det, out in zip(dets, ref, strict=True):
        assert len(det) > 0
        np.testing.assert_allclose(det.boxes, out["boxes"][: len(det)].numpy(), atol=1e-4)
        # Upstream order (beak, leftEye, rightEye, nose, ...) mapped to canonical.
        kp = out["keypoints"][: len(det)].numpy()
        up_nose = UPSTREAM_KEYPOINTRCNN_ORDER.index("hd_nose")
        np.testing.assert_allclose(
            det.keypoints[:, INDEX["hd_nose"], :2], kp[:, up_nose, :2], atol=1e-4
        )
        assert ((det.keypoints[..., 2] >= 0) & (det.keypoints[..., 2] <= 1)).all()


def test_tuned_preset_gives_the_same_top_detections_faster(upstream):
    _, path, images = upstream
    common = dict(device="cpu", score_threshold=SCORE, max_animals=5, **SIZE)
    default = load_estimator("keypoint_rcnn", path, preset="default", **common)
    tuned = load_estimator("keypoint_rcnn", path, preset="tuned", **common)
    t0 = time.perf_counter()
    # Default settings send 100 detections through the keypoint head: one image is enough.
    ref = default.predict(images[:1])
    t1 = time.perf_counter()
    fast = tuned.predict(images)  # both cameras in one forward pass
    t2 = time.perf_counter()
    per_default, per_tuned = (t1 - t0) / len(ref), (t2 - t1) / len(fast)
    print(
        f"KeypointRCNN default {per_default:.2f} s/image, tuned+batched {per_tuned:.2f} s/image, "
        f"ratio {per_default / per_tuned:.1f}x"
    )
    for a, b in zip(ref, fast[:1], strict=True):
        assert len(a) == len(b) == 5
        np.testing.assert_allclose(a.boxes, b.boxes, atol=1e-2)
        np.testing.assert_allclose(a.scores, b.scores, atol=1e-4)
        np.testing.assert_allclose(a.keypoints[..., :2], b.keypoints[..., :2], atol=1e-2)


def test_wrong_checkpoints_say_what_is_wrong(tmp_path):
    torch.save({"model": {"backbone.fc.weight": torch.zeros(2)}}, tmp_path / "other.pth")
    with pytest.raises(WeightsError, match=r"other.pth.*does not fit KeypointRCNN"):
        load_estimator("keypoint_rcnn", tmp_path / "other.pth", device="cpu")
    torch.save([1, 2, 3], tmp_path / "list.pth")
    with pytest.raises(WeightsError, match="holds no KeypointRCNN state_dict"):
        load_estimator("keypoint_rcnn", tmp_path / "list.pth", device="cpu")
    with pytest.raises(WeightsError, match="ships no weights"):
        load_estimator("keypoint_rcnn", None)
