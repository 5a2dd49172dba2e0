"""The ``paper`` mode, case by case against the behaviour of the 3D-MuPPET code it reproduces."""

from __future__ import annotations

import numpy as np
import pytest
from bird_shapes import CENTRES, RIG, SHAPE
from scipy.optimize import least_squares

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.fusion import Fusion, FusionConfig
from muppet3d_ros.core.identity import IdentityConfig, IdentityManager
from muppet3d_ros.core.keypoints import INDEX, KEYPOINT_NAMES
from muppet3d_ros.core.paper import (
    MATCH_KEYPOINTS,
    PaperMatcher,
    _gauss_newton,
    linear_two_view,
    match_views,
    projection_matrices,
    triangulate_paper,
)

POSES = CENTRES[:, None, :] + SHAPE[None]


def view(cam: str, birds: list[int], tracks: list[int]) -> Detections:
    """``cam``'s detections of ``birds`` (in that order) with the given track IDs."""
    uv = RIG[cam].project(POSES[birds])
    kp = np.concatenate([uv, np.ones((*uv.shape[:-1], 1))], axis=-1)
    boxes = np.concatenate([uv.min(axis=1) - 5, uv.max(axis=1) + 5], axis=1)
    n = len(birds)
    return Detections(boxes, np.ones(n), kp, np.array(tracks), np.ones(n, bool), camera=cam)


def views_of(seen: dict[str, list[int]], track_base: int = 0) -> dict[str, Detections]:
    """Each camera's view of its birds; a bird's track in camera c is base + 10 c + bird."""
    return {
        cam: view(cam, birds, [track_base + 10 * c + b for b in birds])
        for c, (cam, birds) in enumerate(seen.items())
    }


def clusters_as_birds(clusters, seen):
    return [{cam: seen[cam][j] for cam, j in cl.items()} for cl in clusters]


def test_the_one_matching_keypoint_is_the_nose_or_the_tail_and_nothing_else_counts():
    # Upstream indexes the name-sorted points: Eval_KPRCNN's 7, TrackingInference's 3.
    kprcnn_names = [
        "hd_beak", "hd_leftEye", "hd_rightEye", "hd_nose", "bp_leftShoulder",
        "bp_rightShoulder", "bp_topKeel", "bp_bottomKeel", "bp_tail",
    ]  # fmt: skip
    assert sorted(kprcnn_names)[7] == MATCH_KEYPOINTS["Eval_KPRCNN"] == "hd_nose"
    assert sorted(KEYPOINT_NAMES)[3] == MATCH_KEYPOINTS["TrackingInference"] == "bp_tail"

    seen = {cam: [0, 1, 2] for cam in RIG.names}
    full = {cam: d.keypoints for cam, d in views_of(seen).items()}
    expected = [{cam: b for cam in RIG.names} for b in range(3)]
    assert sorted(clusters_as_birds(match_views(RIG, full), seen), key=str) == sorted(
        expected, key=str
    )
    # Every other keypoint moved far away: the candidates' ranking and the
    # clustering rest on the tail alone, and still find the birds.
    tail_only = {}
    for cam, kp in full.items():
        kp = kp.copy()
        kp[:, [i for i in range(len(KEYPOINT_NAMES)) if i != INDEX["bp_tail"]], :2] = np.nan
        tail_only[cam] = kp
    assert sorted(clusters_as_birds(match_views(RIG, tail_only), seen), key=str) == sorted(
        expected, key=str
    )
    # Without the tail no candidate has a point to compare: only upstream's last
    # argmin of an all-inf matrix (candidate 0 with itself) makes a two-view cluster.
    no_tail = {cam: kp.copy() for cam, kp in full.items()}
    for kp in no_tail.values():
        kp[:, INDEX["bp_tail"], :2] = np.nan
    clusters = match_views(RIG, no_tail)
    assert len(clusters) == 1 and len(clusters[0]) == 2


def test_a_cluster_needs_two_agreeing_candidates_so_a_bird_seen_twice_is_not_matched():
    # Bird 2 only in cam0 and cam1: one candidate (pair cam0-cam1); pairs with
    # unequal detection counts (cam0-cam2, ...) are skipped, as upstream does.
    seen = {"cam0": [0, 1, 2], "cam1": [2, 0, 1], "cam2": [1, 0], "cam3": [0, 1]}
    kp = {cam: d.keypoints for cam, d in views_of(seen).items()}
    birds = clusters_as_birds(match_views(RIG, kp), seen)
    assert sorted(birds, key=str) == sorted(
        [{cam: b for cam in RIG.names} for b in (0, 1)], key=str
    )
    # Seen by a third camera, bird 2 has three candidates and is a cluster.
    seen["cam2"] = [1, 2, 0]
    seen["cam3"] = [0, 1, 2]
    kp = {cam: d.keypoints for cam, d in views_of(seen).items()}
    birds = clusters_as_birds(match_views(RIG, kp), seen)
    assert {"cam0": 2, "cam1": 2, "cam2": 2, "cam3": 2} in birds


def test_matching_goes_on_in_later_frames_until_all_n_animals_are_bound_then_stops():
    mgr = IdentityManager(RIG, IdentityConfig(mode="paper", num_animals=3))
    # Frame 0: cam3 misses bird 2, so its pairs are skipped and it binds nothing.
    first = {"cam0": [0, 1, 2], "cam1": [2, 0, 1], "cam2": [1, 2, 0], "cam3": [0, 1]}
    a = mgr.associate(0, views_of(first))
    assert len(a.ids) == 3 and not mgr._paper.all_matched
    table = mgr.table()
    assert all("cam3" not in row["tracks"] for row in table.values())
    bird_of = {i: row["tracks"]["cam0"] for i, row in table.items()}  # track 0 + bird
    # Frame 1: all birds everywhere; cam3's tracks are bound through the reference cam0.
    every = {cam: [0, 1, 2] for cam in RIG.names}
    a = mgr.associate(33_000_000, views_of(every))
    assert mgr._paper.all_matched and a.changed
    for i, row in mgr.table().items():
        assert row["tracks"]["cam3"] == 30 + bird_of[i]
    # Frame 2: cam3's tracks are re-created with new IDs; all were bound, so
    # nothing is matched again and cam3 feeds no identity any more.
    views = views_of(every)
    views["cam3"].track_ids += 100
    a = mgr.associate(66_000_000, views)
    assert not a.changed
    assert (a.det_index[RIG.index("cam3")] == -1).all()
    assert (a.det_index[: RIG.index("cam3")] >= 0).all()


def test_paper_mode_needs_the_number_of_animals_and_first_frame_is_renamed():
    with pytest.raises(ValueError, match="num_animals"):
        IdentityConfig(mode="paper")
    with pytest.raises(ValueError):
        PaperMatcher(0)
    with pytest.warns(DeprecationWarning, match="cluster_once"):
        assert IdentityConfig(mode="first_frame").mode == "cluster_once"


def _frame_pixels(seed: int, noise_px: float = 0.3):
    rng = np.random.default_rng(seed)
    return RIG.project(POSES) + rng.normal(0.0, noise_px, (len(RIG), *POSES.shape[:2], 2))


def test_least_squares_refinement_with_distortion_reaches_scipys_optimum():
    px = _frame_pixels(1).reshape(len(RIG), -1, 2)
    obs = np.ones(px.shape[:2], bool)
    P = projection_matrices(RIG)
    start = linear_two_view(P[0], P[1], px[0], px[1])
    ours = _gauss_newton(RIG, start, px, obs)
    for m in range(px.shape[1]):

        def residuals(X, m=m):
            return (RIG.project(X) - px[:, m]).ravel()

        ref = least_squares(residuals, start[m], x_scale="jac", ftol=1e-12, method="trf").x
        np.testing.assert_allclose(ours[m], ref, atol=1e-7)


def test_observations_beyond_mean_plus_two_sd_of_the_frame_are_dropped():
    px = _frame_pixels(2)
    bird, kp, cam = 1, INDEX["bp_tail"], RIG.index("cam3")
    px[cam, bird, kp] += 25.0  # one gross outlier, in neither of the first two views
    res = triangulate_paper(RIG, px)
    assert not res.used[cam, bird, kp]
    np.testing.assert_allclose(res.points[bird, kp], POSES[bird, kp], atol=0.01)

    # The rule itself: after the first refinement, every observation farther than
    # mean + 2 SD of all the frame's errors goes, and only those.
    flat = px.reshape(len(RIG), -1, 2)
    obs = np.ones(flat.shape[:2], bool)
    P = projection_matrices(RIG)
    start = linear_two_view(P[0], P[1], flat[0], flat[1])
    refined = _gauss_newton(RIG, start, flat, obs)
    d = RIG.project(refined) - flat
    err = np.hypot(d[..., 0], d[..., 1])
    dropped = err > err.mean() + 2 * err.std()
    assert dropped.sum() >= 1
    np.testing.assert_array_equal(res.used.reshape(len(RIG), -1), ~dropped)
    # The second solve restarts from the two-view linear points without them.
    again = _gauss_newton(RIG, start, flat, ~dropped)
    np.testing.assert_allclose(res.points.reshape(-1, 3), again, atol=1e-9)


def test_a_point_seen_once_is_not_triangulated():
    px = _frame_pixels(3)
    px[1:, 0, 0] = np.nan
    res = triangulate_paper(RIG, px)
    assert np.isnan(res.points[0, 0]).all() and res.num_views[0, 0] == 0
    assert np.isfinite(res.points[1:]).all()


def test_fusion_in_paper_mode_binds_and_triangulates_every_bird():
    config = FusionConfig.from_dict({"identity.mode": "paper", "identity.num_animals": 3})
    fusion = Fusion(RIG, config)

    class FrameSet:
        def __init__(self, t, views):
            self.stamp_ns, self.views = t, views

    every = {cam: [2, 0, 1] for cam in RIG.names}
    for f in range(3):
        out = fusion.step(FrameSet(f * 33_000_000, views_of(every)))
    assert len(out.ids) == 3
    raw = [fusion.identity.table()[int(i)]["tracks"]["cam0"] for i in out.ids]
    for m, track in enumerate(raw):
        np.testing.assert_allclose(out.keypoints[m], POSES[track], atol=0.01)
