"""Report writing: metrics.json, report.md beside the paper, plots, tracks3d.csv."""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest

from muppet3d_ros.core.camera import Camera
from muppet3d_ros.core.keypoints import BOTTOM_KEEL, KEYPOINT_NAMES
from muppet3d_ros.eval.report import (
    TRACKS3D_HEADER,
    View2D,
    evaluate,
    identity_map,
    write_tracks3d_csv,
)

F, N, K = 12, 3, len(KEYPOINT_NAMES)


def _scene():
    rng = np.random.default_rng(5)
    base = (
        rng.uniform(-0.04, 0.04, size=(N, K, 3))
        + np.array([[0, 0, 1.0], [0.3, 0, 1.0], [0, 0.3, 1.0]])[:, None]
    )
    gt = base[None] + (0.005 * np.arange(F))[:, None, None, None]
    pred = gt[:, [1, 2, 0]] + 0.002  # other slot order, other labels, 2 mm off per axis
    pred_ids = np.tile(np.array([21, 22, 20]), (F, 1))
    pred_ids[6:, 0], pred_ids[6:, 1] = 22, 21  # from frame 6 on, two global IDs swap birds
    return gt, np.array([0, 1, 2]), pred, pred_ids


def test_identity_map_takes_the_majority_match():
    m = np.array([[0, 1, 7], [1, 1, 7], [2, 2, 7], [0, 2, 8]])
    assert identity_map(m) == {7: 1, 8: 2}
    assert identity_map(np.zeros((0, 3), dtype=np.int64)) == {}


def test_evaluate_writes_metrics_report_and_plots(tmp_path):
    gt, gt_ids, pred, pred_ids = _scene()
    cam = Camera(
        "cam1", 800, 600, [[600, 0, 400], [0, 600, 300], [0, 0, 1]], [], np.eye(3), [0, 0, 0]
    )
    uv_gt, uv_pred = cam.project(gt), cam.project(pred)
    box = lambda uv: np.concatenate([uv.min(axis=2), uv.max(axis=2)], axis=-1)  # noqa: E731
    view = View2D(uv_gt, box(uv_gt), gt_ids, uv_pred, box(uv_pred), np.tile([5, 6, 4], (F, 1)))
    metrics = evaluate(
        tmp_path,
        gt3d=gt,
        gt_ids=gt_ids,
        pred3d=pred,
        pred_ids=pred_ids,
        views={"cam1": view},
        meta={"sequence": "toy"},
    )
    on_disk = json.loads((tmp_path / "metrics.json").read_text())
    assert on_disk["meta"]["sequence"] == "toy"
    assert on_disk["paper"]["figures"]["pose3d"]["median"] == pytest.approx(0.007)
    # 2 mm on each axis: error sqrt(3) * 2 mm everywhere.
    assert on_disk["pose3d"]["overall"]["median"] == pytest.approx(0.002 * np.sqrt(3))
    assert metrics["track3d"]["IDS"] == 2  # the swap moves two identities
    assert metrics["track3d"]["trackeval"]["IDSW"] == 2
    assert metrics["track2d"]["cam1"]["MOTA"] == 1 and metrics["track2d"]["cam1"]["IDS"] == 0
    assert "matches" not in on_disk["track3d"]
    report = (tmp_path / "report.md").read_text()
    assert "| RMSE (mm) | 3.5 | 24.0 |" in report
    assert "| PCK10 (%) | 100.0 | 92.5 |" in report and "| IDS | 2 | 8 |" in report
    assert "paper (combined) | 0.86 | 0.98" in report
    for name in (
        "error_per_keypoint.png",
        "identity_timeline_3d.png",
        "identity_timeline_cam1.png",
    ):
        assert (tmp_path / name).stat().st_size > 1000
    # Matching by identity sees the swap as wrong poses; assignment does not.
    by_id = evaluate(
        tmp_path / "id", gt3d=gt, gt_ids=gt_ids, pred3d=pred, pred_ids=pred_ids, match="identity"
    )
    assert by_id["pose3d"]["overall"]["pck10"] < 1


def test_tracks3d_csv_rows_and_missing_values(tmp_path):
    ids = np.array([[3, -1], [3, 4]])
    kp = np.arange(2 * 2 * K * 3, dtype=float).reshape(2, 2, K, 3) / 100
    kp[1, 1, BOTTOM_KEEL] = np.nan
    conf = np.full((2, 2, K), 0.5)
    views = np.full((2, 2, K), 3)
    path = tmp_path / "tracks3d.csv"
    write_tracks3d_csv(path, np.array([0, 1]), np.array([10, 20]), ids, kp, conf, views)
    with path.open() as fh:
        rows = list(csv.reader(fh))
    assert tuple(rows[0]) == TRACKS3D_HEADER
    assert len(rows) == 1 + 3 * K
    keel = next(r for r in rows[1:] if r[2] == "4" and r[3] == "bp_bottomKeel")
    assert keel[:2] == ["1", "20"] and keel[4:7] == ["nan", "nan", "nan"] and keel[8] == "3"
    first = rows[1]
    assert first[3] == KEYPOINT_NAMES[0] and float(first[4]) == pytest.approx(kp[0, 0, 0, 0])
