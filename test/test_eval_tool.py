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
