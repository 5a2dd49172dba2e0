"""Fusion step on exact geometry: poses, states, views, bad input, retirement, config."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from test_identity import CENTRES, RIG, poses, view

from muppet3d_ros.core.fusion import (
    STATE_COASTING,
    STATE_CONFIRMED,
    STATE_TENTATIVE,
    Fusion,
    FusionConfig,
    flat_fields,
)
from muppet3d_ros.core.sync import FrameSet

CONFIG_YAML = Path(__file__).resolve().parents[1] / "config" / "fusion.yaml"
DT = 33_333_333


def frame(f: int, p: np.ndarray, cameras=None) -> FrameSet:
    cameras = RIG.names if cameras is None else cameras
    views = {n: view(n, p, 10 * RIG.index(n) + np.arange(1, len(p) + 1)) for n in cameras}
    return FrameSet(f * DT, views)


def test_exact_views_give_exact_poses_and_state_progression():
    p = poses(CENTRES)
    fusion = Fusion(RIG, FusionConfig())
    outs = [fusion.step(frame(f, p)) for f in range(4)]
    assert list(outs[0].ids) == [1, 2, 3]
    assert outs[0].table_changed and not outs[1].table_changed
    # Three or more agreeing views confirm an identity at once.
    assert [list(o.state) for o in outs] == [[STATE_CONFIRMED] * 3] * 4
    last = outs[-1]
    order = np.argsort(
        [np.linalg.norm(last.keypoints[m, 0] - p[:, 0], axis=1).argmin() for m in range(3)]
    )
    np.testing.assert_allclose(last.keypoints[order], p, atol=1e-6)
    assert (last.num_views == 4).all()
    np.testing.assert_allclose(last.confidence, 1.0)
    assert (last.reproj_error < 1e-3).all()
    for row in last.table.values():
        assert len(row["tracks"]) == 4
        assert all(c < 1e-3 for c in row["costs"].values())


def test_two_views_confirm_an_identity_after_confirm_frames_agreeing_frame_sets():
    p = poses(CENTRES)
    fusion = Fusion(RIG, FusionConfig())
    outs = [fusion.step(frame(f, p, ["cam0", "cam1"])) for f in range(4)]
    assert [list(o.state) for o in outs] == [[STATE_TENTATIVE] * 3] * 2 + [
        [STATE_CONFIRMED] * 3
    ] * 2


def test_missing_and_unknown_views_and_coasting():
    p = poses(CENTRES)
    fusion = Fusion(RIG, FusionConfig())
    for f in range(3):
        fusion.step(frame(f, p))
    out = fusion.step(frame(3, p, ["cam0", "cam2", "cam3"]))
    assert (out.num_views == 3).all() and (out.state == STATE_CONFIRMED).all()
    fs = frame(4, p)
    fs.views["cam9"] = fs.views["cam0"]
    out = fusion.step(fs)
    assert fusion.counters["unknown_camera"] == 1
    assert "cam9" in out.problems[0] and (out.num_views == 4).all()
    out = fusion.step(FrameSet(5 * DT, {}))
    assert (out.state == STATE_COASTING).all()
    assert (out.num_views == 0).all() and (out.confidence == 0).all()
    assert np.isnan(out.reproj_error).all()
    assert np.isfinite(out.keypoints).all()  # the filter's prediction


def test_identities_retire_and_ids_are_never_reused():
    p = poses(CENTRES)
    cfg = FusionConfig.from_dict({"identity.retire_after_s": 0.5})
    fusion = Fusion(RIG, cfg)
    fusion.step(frame(0, p))
    out = fusion.step(FrameSet(int(0.6e9), {}))
    assert len(out.ids) == 0
    assert sum(e.startswith("retired id") for e in out.events) == 3
    out = fusion.step(frame(30, p[:1]))
    assert list(out.ids) == [4]
    fusion.reset()
    assert list(fusion.step(frame(40, p[:1])).ids) == [5]


def test_runs_are_deterministic():
    p = poses(CENTRES)
    a = [Fusion(RIG).step(frame(f, p + 0.01 * f)) for f in range(3)]
    b = [Fusion(RIG).step(frame(f, p + 0.01 * f)) for f in range(3)]
    for x, y in zip(a, b, strict=True):
        np.testing.assert_array_equal(x.keypoints, y.keypoints)
        assert x.events == y.events


def test_config_from_nested_or_dotted_keys_and_yaml():
    nested = FusionConfig.from_dict({"identity": {"mode": "cluster_once"}, "confirm_frames": 2})
    dotted = FusionConfig.from_dict({"identity.mode": "cluster_once", "confirm_frames": 2})
    assert nested == dotted and nested.identity.mode == "cluster_once"
    with pytest.raises(ValueError, match="unknown keys \\['gate'\\]"):
        FusionConfig.from_dict({"identity.gate": 1})
    with pytest.raises(ValueError, match="unknown key 'foo'"):
        FusionConfig.from_dict({"foo": 1})
    with pytest.raises(ValueError, match="mode 'ours' is unknown"):
        FusionConfig.from_dict({"identity.mode": "ours"})
    # The shipped parameter file states every default explicitly (NaN: "not given").
    shipped, default = flat_fields(FusionConfig.from_yaml(CONFIG_YAML)), flat_fields(FusionConfig())
    assert shipped.keys() == default.keys()
    for key, value in default.items():
        assert shipped[key] == value or (value != value and shipped[key] != shipped[key]), key


def test_garbage_detections_are_not_used_and_do_not_crash():
    p = poses(CENTRES)
    fusion = Fusion(RIG, FusionConfig())
    for f in range(3):
        fusion.step(frame(f, p))
    fs = frame(3, p)
    bad = fs.views["cam1"]
    bad.boxes[:] = np.nan
    bad.keypoints[..., :2] = np.inf
    fs.views["cam3"] = fs.views["cam3"].select(np.zeros(3, bool))
    out = fusion.step(fs)
    assert (out.num_views == 2).all() and (out.state == STATE_CONFIRMED).all()
    assert list(out.ids) == [1, 2, 3] and not out.table_changed


def test_reconfigure_applies_from_the_next_frame_set_and_refuses_what_is_built_once():
    p = poses(CENTRES)
    fusion = Fusion(RIG, FusionConfig())
    first = fusion.step(frame(0, p, ["cam0", "cam1"]))
    assert list(first.state) == [STATE_TENTATIVE] * 3
    fusion.reconfigure(FusionConfig.from_dict({"confirm_frames": 2, "skeleton.enabled": False}))
    # Two agreeing frame sets now confirm (three by default), the identities kept.
    second = fusion.step(frame(1, p, ["cam0", "cam1"]))
    assert list(second.ids) == list(first.ids) and list(second.state) == [STATE_CONFIRMED] * 3
    assert not fusion._skeleton.config.enabled  # the bank places by the new section
    with pytest.raises(ValueError, match=r"smoothing\.accel_std.*restart"):
        fusion.reconfigure(FusionConfig.from_dict({"smoothing.accel_std": 1.0}))
    assert fusion.config.confirm_frames == 2 and fusion.config.smoothing.accel_std == 30.0
