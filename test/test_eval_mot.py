"""MOT files and tracking metrics: known answers and motmetrics/TrackEval agreement."""

from __future__ import annotations

import numpy as np
import pytest

from muppet3d_ros.eval.mot import (
    Tracks,
    evaluate_mot2d,
    evaluate_mot3d,
    read_mot2d,
    read_mot3d,
    write_mot2d,
    write_mot3d,
)

FRAMES = 30


def _gt2d(birds: int = 3) -> Tracks:
    f = np.repeat(np.arange(FRAMES), birds)
    i = np.tile(np.arange(1, birds + 1), FRAMES)
    x = 100.0 * i + 3.0 * f
    boxes = np.column_stack([x, 50 + 0 * x, np.full(x.size, 60.0), np.full(x.size, 40.0)])
    return Tracks(f, i, boxes, None)


def _gt3d(birds: int = 3) -> Tracks:
    f = np.repeat(np.arange(FRAMES), birds)
    i = np.tile(np.arange(1, birds + 1), FRAMES)
    pos = np.column_stack([0.3 * i + 0.01 * f, 0.2 + 0 * f, 0.5 + 0 * f])
    return Tracks(f, i, pos, None)


def _switch(t: Tracks, at: int) -> Tracks:
    """Track 1 takes a new identity from frame ``at`` on: one identity switch."""
    ids = t.id.copy()
    ids[(t.id == 1) & (t.frame >= at)] = 99
    return Tracks(t.frame, ids, t.data, t.conf)


def test_mot_files_round_trip_with_one_based_frames(tmp_path):
    gt = _gt2d()
    write_mot2d(tmp_path / "gt.txt", gt)
    first = (tmp_path / "gt.txt").read_text().splitlines()[0].split(",")
    assert first[0] == "1" and first[1] == "1" and first[7:] == ["-1", "-1", "-1"]
    back = read_mot2d(tmp_path / "gt.txt")
    np.testing.assert_array_equal(back.frame, gt.frame)
    np.testing.assert_array_equal(back.id, gt.id)
    np.testing.assert_allclose(back.data, gt.data, atol=1e-3)
    g3 = _gt3d()
    write_mot3d(tmp_path / "gt3d.txt", g3)
    assert len((tmp_path / "gt3d.txt").read_text().splitlines()[0].split(",")) == 5
    back3 = read_mot3d(tmp_path / "gt3d.txt")
    np.testing.assert_allclose(back3.data, g3.data, atol=1e-6)
    np.testing.assert_array_equal(back3.frame, g3.frame)


def test_bad_rows_are_reported_with_file_and_line(tmp_path):
    p = tmp_path / "bad.txt"
    p.write_text("1,1,0,0,10,10,1,-1,-1,-1\n2,1,zero,0,10,10,1,-1,-1,-1\n")
    with pytest.raises(ValueError, match=r"bad.txt:2"):
        read_mot2d(p)
    p.write_text("0,1,0,0,10,10,1\n")
    with pytest.raises(ValueError, match="1-based"):
        read_mot2d(p)
    p.write_text("1,1,0,0\n")
    with pytest.raises(ValueError, match="at least 6"):
        read_mot2d(p)


def test_drop_ignored_removes_only_conf_zero_rows(tmp_path):
    p = tmp_path / "gt.txt"
    p.write_text("1,1,0,0,10,10,1,-1,-1,-1\n1,2,50,0,10,10,0,-1,-1,-1\n2,1,0,0,10,10,1,-1,-1,-1\n")
    assert len(read_mot2d(p)) == 3
    kept = read_mot2d(p, drop_ignored=True)
    assert len(kept) == 2 and set(kept.id) == {1}


def test_perfect_tracker_2d_and_3d():
    for gt, evaluate in ((_gt2d(), evaluate_mot2d), (_gt3d(), evaluate_mot3d)):
        pred = Tracks(gt.frame, gt.id + 40, gt.data, None)  # any labels, consistently used
        r = evaluate(gt, pred)
        assert r["MOTA"] == 1 and r["HOTA"] == pytest.approx(1) and r["IDF1"] == 1
        assert r["IDS"] == 0 and r["MT"] == 3 and r["ML"] == 0
        assert r["trackeval"]["MOTA"] == 1


def test_one_identity_switch_is_counted_once_by_both_tools():
    for gt, evaluate in ((_gt2d(), evaluate_mot2d), (_gt3d(), evaluate_mot3d)):
        r = evaluate(gt, _switch(gt, at=FRAMES // 2))
        assert r["IDS"] == 1 and r["trackeval"]["IDSW"] == 1
        assert r["MOTA"] == pytest.approx(1 - 1 / len(gt))
        assert r["HOTA"] < 1 and r["IDF1"] < 1 and r["AssA"] < 1 and r["DetA"] == pytest.approx(1)


def test_3d_gate_is_30_mm():
    gt = _gt3d(birds=1)
    near = Tracks(gt.frame, gt.id, gt.data + np.array([0.025, 0, 0]), None)
    far = Tracks(gt.frame, gt.id, gt.data + np.array([0.035, 0, 0]), None)
    r_near, r_far = evaluate_mot3d(gt, near), evaluate_mot3d(gt, far)
    assert r_near["MOTA"] == 1 and r_near["trackeval"]["MOTA"] == 1
    assert r_near["motp_distance"] == pytest.approx(0.025**2)
    assert r_far["recall"] == 0 and r_far["MOTA"] == -1 and r_far["trackeval"]["MOTA"] == -1
    assert r_far["ML"] == 1


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_motmetrics_and_trackeval_agree_on_mota_for_noisy_trackers(seed):
    rng = np.random.default_rng(seed)
    gt2, gt3 = _gt2d(birds=4), _gt3d(birds=4)
    n = len(gt2)
    keep = rng.random(n) > 0.15  # misses
    jitter2 = rng.normal(0, 4, size=(n, 4)) * [1, 1, 0, 0]
    jitter3 = rng.normal(0, 0.01, size=(n, 3))
    ids = _switch(gt2, at=10 + seed).id
    extra_f = rng.integers(0, FRAMES, size=8)  # false positives
    for gt, jitter, extra in (
        (
            gt2,
            jitter2,
            np.column_stack(
                [rng.uniform(0, 900, 8), rng.uniform(0, 300, 8), np.full(8, 60.0), np.full(8, 40.0)]
            ),
        ),
        (gt3, jitter3, rng.uniform(2, 3, size=(8, 3))),
    ):
        pred = Tracks(
            np.concatenate([gt.frame[keep], extra_f]),
            np.concatenate([ids[keep], 500 + np.arange(8)]),
            np.concatenate([gt.data[keep] + jitter[keep], extra]),
            None,
        )
        r = (evaluate_mot2d if gt.dim == 4 else evaluate_mot3d)(gt, pred)
        assert r["MOTA"] == pytest.approx(r["trackeval"]["MOTA"], abs=1e-12)
        assert r["IDS"] == r["trackeval"]["IDSW"]
        assert r["IDF1"] == pytest.approx(r["trackeval"]["IDF1"], abs=1e-12)
        assert 0 < r["HOTA"] < 1 and r["MOTA"] < 1


def test_duplicate_identity_in_a_frame_is_rejected():
    gt = _gt3d(birds=1)
    dup = Tracks(np.r_[gt.frame, 0], np.r_[gt.id, 1], np.vstack([gt.data, gt.data[:1]]), None)
    with pytest.raises(ValueError, match="identity twice"):
        evaluate_mot3d(gt, dup)


def test_empty_prediction_scores_zero_without_crashing():
    gt = _gt2d()
    empty = Tracks(np.zeros(0), np.zeros(0), np.zeros((0, 4)), None)
    r = evaluate_mot2d(gt, empty)
    assert r["MOTA"] == 0 and r["HOTA"] == 0 and r["ML"] == 3
