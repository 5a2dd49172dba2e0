"""The data check of a calibration: each camera's views against what the others agree on."""

from __future__ import annotations

import copy
from itertools import pairwise

import cv2
import h5py
import numpy as np
import pytest
from realdata import REALDATA

from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.camera import Rig
from muppet3d_ros.core.triangulation import triangulate_dlt
from muppet3d_ros.core.view_consistency import ViewConsistency, ViewConsistencyConfig
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate
from muppet3d_ros.sim.visibility import VISIBLE

MOUSE = REALDATA / "mouse-4cam"


def _mouse_labels(rig: Rig) -> np.ndarray:
    """``(F, C, 1, 15, 2)`` SLEAP labels of the session, cameras in rig order, NaN missing."""
    views = []
    for cam in rig.names:
        with h5py.File(MOUSE / cam / f"minimal_{cam}_proofread.analysis.h5") as f:
            views.append(f["tracks"][:].transpose(3, 0, 2, 1))  # tracks x xy x nodes x frames
    return np.stack(views, axis=1)


@pytest.fixture(scope="module")
def mouse():
    rig = load_calibration(MOUSE / "calibration.toml")
    labels = _mouse_labels(rig)
    frames = len(labels)
    check = ViewConsistency(rig.names, ViewConsistencyConfig(window=frames))
    seen = np.isfinite(labels).all(axis=-1)
    for f in range(frames):
        check.update(rig, labels[f], seen[f])
    return rig, labels, check


def test_mouse_session_names_side_and_only_side(mouse):
    _, _, check = mouse
    summary = check.summary()
    assert check.flagged == ["side"]
    np.testing.assert_array_equal(check.weights, [1, 1, 0, 1])  # back, mid, side, top
    assert summary["side"]["reason"].startswith("flagged:")
    assert "back, mid, top" in summary["side"]["reason"]
    # The file gives side top's pose: its views miss by about what Anipose's own 3D
    # misses them by (92 px), the others' by 5-12 px.
    assert 80 < summary["side"]["error_px"] < 110
    for cam in ("back", "mid", "top"):
        assert summary[cam]["error_px"] < 15, summary[cam]
        assert summary[cam]["reason"].startswith("consistent:")
        assert summary[cam]["agreeing"] == 1.0
    assert summary["side"]["agreeing"] == 0.0
    assert summary["side"]["score"] > 1.5 * check.config.flag_ratio  # clearly, not barely


def test_mouse_fit_of_the_agreeing_cameras_is_their_own_triangulation(mouse):
    rig, labels, check = mouse
    fit = check.fit_px()
    # back, mid and top alone reproject at 7.1 / 2.6 / 3.3 px (plain DLT of the three).
    for cam, expected in (("back", 7.1), ("mid", 2.6), ("top", 3.3)):
        assert abs(fit[cam] - expected) < 0.5, fit
    assert np.isnan(fit["side"])
    # The same figure computed here directly: DLT of back, mid and top over every frame.
    C = len(rig)
    px = labels.transpose(1, 0, 2, 3, 4).reshape(C, -1, 2)
    seen = np.isfinite(px).all(axis=-1)
    xy = rig.undistort(px)
    agreeing = np.array([name != "side" for name in rig.names])
    points = triangulate_dlt(rig.extrinsics, xy, (seen & agreeing[:, None]).astype(float))
    err = np.linalg.norm(rig.project(points) - px, axis=-1)
    for c, cam in enumerate(rig.names):
        if agreeing[c]:
            assert fit[cam] == pytest.approx(np.nanmedian(err[c]), rel=1e-9)


@pytest.fixture(scope="module")
def flock():
    seq = generate(Scenario(n_animals=4, duration_s=1.5, seed=7))
    pixels = seq.keypoints2d + np.random.default_rng(7).normal(0, 1.0, seq.keypoints2d.shape)
    return seq.rig, pixels, seq.visibility == VISIBLE


def _turned(rig: Rig, index: int, degrees: float) -> Rig:
    """``rig`` with camera ``index`` turned by ``degrees`` about its own centre."""
    cams = [copy.deepcopy(c) for c in rig]
    axis = np.array([0.3, 1.0, 0.2]) / np.linalg.norm([0.3, 1.0, 0.2])
    centre = cams[index].center
    cams[index].R = cv2.Rodrigues(np.deg2rad(degrees) * axis)[0] @ cams[index].R
    cams[index].t = -cams[index].R @ centre
    return Rig(cams, rig.world_frame)


def _run(rig: Rig, pixels: np.ndarray, visible: np.ndarray) -> tuple[ViewConsistency, list]:
    check = ViewConsistency(rig.names)
    flagged = []
    for f in range(len(pixels)):
        check.update(rig, pixels[f], visible[f])
        flagged.append(check.flagged)
    return check, flagged


def test_consistent_simulated_rig_flags_nothing(flock):
    rig, pixels, visible = flock
    check, flagged = _run(rig, pixels, visible)
    assert not any(flagged)
    np.testing.assert_array_equal(check.weights, np.ones(len(rig)))
    for cam, h in check.summary().items():
        assert h["frames"] >= check.config.min_frames, (cam, h)
        assert h["error_px"] < 3.0 and h["score"] < check.config.clear_ratio, (cam, h)
        assert h["reason"].startswith("consistent:")


@pytest.mark.parametrize("bad", [1, 2])
def test_camera_with_perturbed_extrinsics_is_flagged_without_being_named(flock, bad):
    rig, pixels, visible = flock
    wrong = _turned(rig, bad, 2.0)  # the views stay those of the true rig
    check, flagged = _run(wrong, pixels, visible)
    name = rig.names[bad]
    assert check.flagged == [name]
    assert check.weights[bad] == 0.0
    assert np.all(np.delete(check.weights, bad) == 1.0)
    # Flagged once, after enough frame sets, and never cleared again: no flicker.
    first = next(i for i, f in enumerate(flagged) if f)
    assert first + 1 >= check.config.min_frames
    assert all(f == [name] for f in flagged[first:])
    summary = check.summary()
    assert summary[name]["error_px"] > 4 * max(
        h["error_px"] for cam, h in summary.items() if cam != name
    )


def test_flag_has_hysteresis_and_clears_once_the_views_agree_again(flock):
    rig, pixels, visible = flock
    # Camera 1's images offset (10 px, then 3.5 px), then right, then offset again.
    offset = np.concatenate([np.full(12, 10.0), np.full(11, 3.5), np.zeros(11), np.full(11, 3.5)])
    shifted = pixels.copy()
    shifted[:, 1, ..., 0] += offset[: len(pixels), None, None]
    config = ViewConsistencyConfig(window=5, min_frames=5, agree_box=0.06)
    check = ViewConsistency(rig.names, config)
    flagged, scores = [False], []
    for f in range(len(pixels)):
        check.update(rig, shifted[f], visible[f])
        h = check.summary()["cam1"]
        flagged.append(h["flagged"])
        scores.append(h["score"])
    flagged = flagged[1:]
    band = [config.clear_ratio < s < config.flag_ratio for s in scores]
    for f, (was, now) in enumerate(pairwise([False, *flagged])):
        if now and not was:
            assert scores[f] >= config.flag_ratio, (f, scores[f])
        if was and not now:
            assert scores[f] <= config.clear_ratio, (f, scores[f])
    # Held by the hysteresis: flagged with a score no longer at flag_ratio.
    assert any(b and fl for b, fl in zip(band, flagged, strict=True))
    assert flagged[11] and not flagged[33]
    assert check.summary()["cam0"]["flagged"] is False


def test_weights_fall_between_clear_and_flag_ratio(flock):
    rig, pixels, visible = flock
    check, _ = _run(_turned(rig, 1, 0.5), pixels, visible)
    h = check.summary()["cam1"]
    cfg = check.config
    assert cfg.clear_ratio < h["score"] < cfg.flag_ratio, h
    expected = (cfg.flag_ratio - h["score"]) / (cfg.flag_ratio - cfg.clear_ratio)
    assert h["weight"] == pytest.approx(expected)
    assert not h["flagged"] and h["reason"].startswith("suspect:")


def test_too_few_cameras_or_frames_judge_nothing(flock):
    rig, pixels, visible = flock
    pair = rig.subset(rig.names[:2])
    check = ViewConsistency(pair.names)
    for f in range(30):
        check.update(pair, pixels[f, :2], visible[f, :2])
    assert check.flagged == [] and np.all(check.weights == 1.0)
    assert check.summary()["cam0"]["reason"].startswith("not judged:")
    check = ViewConsistency(rig.names)
    check.update(rig, pixels[0], visible[0])
    assert check.summary()["cam0"]["reason"].startswith("not judged yet: 1 of the 20")
    frame = check.update(rig, np.full_like(pixels[0], np.nan), visible[0])
    assert not frame.agreeing.any() and np.isnan(frame.error_px).all()


def test_bad_input_says_what_and_how(flock):
    rig, pixels, visible = flock
    check = ViewConsistency(rig.names)
    with pytest.raises(ValueError, match="make a new one when the rig changes"):
        check.update(rig.subset(rig.names[:3]), pixels[0, :3], visible[0, :3])
    with pytest.raises(ValueError, match=r"must be \(C, M, K, 2\) and \(C, M, K\)"):
        check.update(rig, pixels[0, :, :, :, 0], visible[0])
    with pytest.raises(ValueError, match="clear_ratio"):
        ViewConsistencyConfig(flag_ratio=2.0, clear_ratio=3.0)
