"""``muppet3d eval`` on a small 3D-POP sequence and a tracks3d.csv."""

from __future__ import annotations

import json

import numpy as np
import pytest
from test_eval_pop3d import _truth, write_fixture

from muppet3d_ros.cli import main
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES
from muppet3d_ros.eval.report import read_tracks3d_csv, write_tracks3d_csv

K = len(KEYPOINT_NAMES)


def _predictions(path):
    truth = _truth() + np.array([0.001, 0.0, 0.0])
    F, N = truth.shape[:2]
    write_tracks3d_csv(
        path,
        np.arange(F),
        1000 * np.arange(F),
        np.tile([101, 100], (F, 1)),  # other labels, other order than the GT
        truth[:, ::-1],
        np.full((F, N, K), 0.9),
        np.full((F, N, K), 3),
    )
    return truth


def test_tracks3d_round_trip(tmp_path):
    truth = _predictions(tmp_path / "t.csv")
    back = read_tracks3d_csv(tmp_path / "t.csv")
    np.testing.assert_array_equal(back.ids, np.tile([100, 101], (truth.shape[0], 1)))
    np.testing.assert_allclose(back.keypoints, truth, atol=1e-6, equal_nan=True)
    assert (back.views == 3).all() and back.stamps_ns[2] == 2000


def test_eval_command_scores_a_sequence(tmp_path, capsys):
    seq = write_fixture(tmp_path / "pop")
    _predictions(tmp_path / "tracks3d.csv")
    out = tmp_path / "report"
    rc = main(["eval", str(seq), "--pred", str(tmp_path / "tracks3d.csv"), "--out", str(out)])
    assert rc == 0
    assert "median 1.0 mm" in capsys.readouterr().out
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["pose3d"]["overall"]["median"] == pytest.approx(0.001, abs=1e-6)
    assert metrics["pose3d"]["overall"]["pck10"] == 1
    assert list(metrics["pose3d"]["per_num_animals"]) == ["2"]
    assert metrics["track3d"]["MOTA"] == 1 and metrics["track3d"]["IDS"] == 0
    assert (out / "report.md").is_file()


def test_eval_command_reports_bad_input_without_a_traceback(tmp_path, capsys):
    seq = write_fixture(tmp_path / "pop")
    (tmp_path / "bad.csv").write_text("frame,id\n1,2\n")
    rc = main(["eval", str(seq), "--pred", str(tmp_path / "bad.csv"), "--out", str(tmp_path)])
    assert rc == 2
    assert "columns" in capsys.readouterr().err


def test_fusion_outputs_become_tracks3d_slots(tmp_path):
    from muppet3d_ros.core.fusion import FusionOutput
    from muppet3d_ros.eval.report import tracks3d_from_outputs

    def out(stamp, ids):
        n = len(ids)
        kp = np.arange(n * K * 3, dtype=float).reshape(n, K, 3) + stamp
        return FusionOutput(
            stamp,
            np.array(ids),
            kp,
            np.full((n, K), 0.8),
            np.full((n, K), 2),
            np.zeros(n),
            np.ones(n, dtype=np.uint8),
            {},
            False,
            [],
        )

    t = tracks3d_from_outputs([out(10, [3]), out(20, [1, 3])])
    np.testing.assert_array_equal(t.ids, [[-1, 3], [1, 3]])
    assert t.keypoints[0, 1, 0, 0] == 10 and np.isnan(t.keypoints[0, 0]).all()
    assert t.keypoints[1, 1, 0, 0] == 20 + K * 3 and (t.views[1] == 2).all()
    write_tracks3d_csv(
        tmp_path / "t.csv", t.frames, t.stamps_ns, t.ids, t.keypoints, t.confidence, t.views
    )
    back = read_tracks3d_csv(tmp_path / "t.csv")
    np.testing.assert_array_equal(back.ids, t.ids)
