"""ONNX backends: the fast model in ONNX Runtime finds what PyTorch finds; the YOLO-pose and
top-down decoders, on real exports in those layouts, find the rendered birds; cards are checked."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from muppet3d_ros.models.base import WeightsError
from muppet3d_ros.models.evaluate import pose_accuracy
from muppet3d_ros.models.factory import default_weights, load_estimator
from muppet3d_ros.models.onnx_export import export_layout
from muppet3d_ros.models.top_down import decode_heatmaps, decode_simcc

# ONNX Runtime and PyTorch differ by float rounding (about 1e-5 in the logits): positions
# agree to this, in image pixels, and scores to 1e-4.
TOLERANCE_PX = 1e-3


@pytest.fixture(scope="module")
def rendered():
    """Held-out views (a seed the shipped weights were not trained on) and their truth."""
    from muppet3d_ros.sim.render import Renderer
    from muppet3d_ros.sim.scenario import Scenario
    from muppet3d_ros.sim.sequence import generate

    seq = generate(Scenario(n_animals=8, duration_s=0.2, seed=1003))
    renderer = Renderer(seq.rig, len(seq.ids), seed=1003)
    views = [(t, c) for t in (0, seq.n_frames - 1) for c in range(len(seq.rig))]
    images = [renderer.render(seq, t, c) for t, c in views]
    return images, [seq.gt_detections(t, c) for t, c in views]


@pytest.fixture(scope="module")
def exports(tmp_path_factory):
    out = tmp_path_factory.mktemp("onnx")
    weights = default_weights("fast")
    cards = {layout: export_layout(weights, layout, out / layout) for layout in ("yolo_pose",)}
    cards["fast_pose"] = export_layout(weights, "fast_pose", out / "fast")
    cards["top_down"] = export_layout(weights, "top_down", out / "td")
    cards["top_down_simcc"] = export_layout(weights, "top_down", out / "simcc", "simcc")
    return cards


def _score(est, rendered) -> dict[str, float]:
    images, truth = rendered
    preds = est.predict(images)  # every camera's image in one run
    return pose_accuracy(preds, [t.boxes for t in truth], [t.keypoints for t in truth])


def test_onnxruntime_gives_the_pytorch_detections(rendered, exports) -> None:
    images, _ = rendered
    torch_est = load_estimator("fast", device="cpu")
    expected = torch_est.predict(images)
    assert sum(len(d) for d in expected) >= 20
    for est in (
        load_estimator("fast", backend="onnxruntime", threads=2, device="cpu"),
        load_estimator("onnx", exports["fast_pose"], device="cpu"),  # the written export
    ):
        for e, g in zip(expected, est.predict(images), strict=True):
            assert len(g) == len(e)
            np.testing.assert_allclose(g.boxes, e.boxes, atol=TOLERANCE_PX)
            np.testing.assert_allclose(g.scores, e.scores, atol=1e-4)
            np.testing.assert_allclose(
                g.keypoints[..., :2], e.keypoints[..., :2], atol=TOLERANCE_PX
            )
            np.testing.assert_allclose(g.keypoints[..., 2], e.keypoints[..., 2], atol=1e-4)
            assert g.keypoint_names == e.keypoint_names


def test_yolo_pose_export_finds_the_birds(rendered, exports) -> None:
    card = yaml.safe_load(exports["yolo_pose"].read_text())
    assert card["layout"] == "yolo_pose" and card["model"]["letterbox"] == "centre"
    est = load_estimator("onnx", exports["yolo_pose"], device="cpu")
    acc = _score(est, rendered)
    # Regressed keypoints without the fast decoder's heatmap snapping: less precise.
    assert acc["recall"] > 0.9 and acc["precision"] > 0.9
    assert acc["pck10"] > 0.75


@pytest.mark.parametrize("layout", ["top_down", "top_down_simcc"])
def test_top_down_export_finds_the_birds(rendered, exports, layout) -> None:
    est = load_estimator("onnx", exports[layout], device="cpu")
    acc = _score(est, rendered)
    assert acc["recall"] > 0.9 and acc["precision"] > 0.9
    assert acc["pck10"] > 0.6


def test_heatmap_and_simcc_decoding_place_a_known_peak() -> None:
    heat = np.zeros((1, 2, 8, 12), np.float32)
    heat[0, 0, 3, 5] = 1.0
    heat[0, 0, 3, 6] = 0.5  # the right neighbour is higher: a quarter cell right
    heat[0, 1, 6, 2] = 0.8
    kp = decode_heatmaps(heat, (48, 32), offset=0.0)
    np.testing.assert_allclose(kp[0, 0], [5.25 * 4, 3 * 4, 1.0])  # rows equal: no step
    np.testing.assert_allclose(kp[0, 1, 2], 0.8)
    simcc_x = np.zeros((1, 1, 96), np.float32)
    simcc_y = np.zeros((1, 1, 64), np.float32)
    simcc_x[0, 0, 40], simcc_y[0, 0, 21] = 0.9, 0.7
    np.testing.assert_allclose(decode_simcc(simcc_x, simcc_y, 2.0)[0, 0], [20.0, 10.5, 0.7])


def test_cards_that_do_not_fit_name_the_file_and_the_fix(tmp_path, exports) -> None:
    with pytest.raises(WeightsError, match=r"does not exist.*export-onnx"):
        load_estimator("onnx", tmp_path / "missing.onnx")
    doc = yaml.safe_load(exports["yolo_pose"].read_text())
    bad = tmp_path / "bad.yaml"
    bad.write_text(yaml.safe_dump({**doc, "layout": "centernet"}))
    with pytest.raises(WeightsError, match="layout 'centernet' is not one of"):
        load_estimator("onnx", bad)
    moved = {**doc, "model": {**doc["model"], "onnx": "elsewhere.onnx"}}
    bad.write_text(yaml.safe_dump(moved))
    with pytest.raises(WeightsError, match="relative to the card"):
        load_estimator("onnx", bad)
    # A card whose keypoints are not the skeleton's is refused at start-up.
    with pytest.raises(WeightsError, match="keypoint"):
        load_estimator("onnx", exports["yolo_pose"], skeleton="mouse")
    # Wrong class count: the output rows no longer divide into keypoints.
    doc["model"]["onnx"] = str(exports["yolo_pose"].with_suffix(".onnx"))
    doc["model"]["classes"] = 3
    bad.write_text(yaml.safe_dump(doc))
    est = load_estimator("onnx", bad, device="cpu")
    with pytest.raises(WeightsError, match="not the YOLO layout"):
        est.predict([np.zeros((360, 640, 3), np.uint8)])
    with pytest.raises(ValueError, match="runs in PyTorch only"):
        load_estimator("keypoint_rcnn", "x.pth", backend="onnxruntime")
