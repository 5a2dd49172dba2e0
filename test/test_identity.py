"""Cross-view identity on exact geometry: clustering, costs, binding, switch detection."""

from __future__ import annotations

import pickle

import numpy as np
import pytest
from bird_shapes import CENTRES, RIG, SHAPE

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.identity import (
    IdentityConfig,
    IdentityManager,
    cluster_detections,
    reprojection_costs,
)
from muppet3d_ros.core.identity_events import IdentityEvent, IdentityEventKind, reset_event


def poses(centres: np.ndarray) -> np.ndarray:
    return centres[:, None, :] + SHAPE[None]


def view(name: str, pose3d: np.ndarray, tracks, shift_px: float = 0.0) -> Detections:
    uv = RIG[name].project(pose3d) + shift_px
    kp = np.concatenate([uv, np.ones((*uv.shape[:-1], 1))], axis=-1)
    boxes = np.concatenate([uv.min(axis=1) - 5, uv.max(axis=1) + 5], axis=1)
    n = len(pose3d)
    return Detections(boxes, np.ones(n), kp, np.asarray(tracks), np.ones(n, bool), camera=name)


def scene(pose3d: np.ndarray, order_seed: int = 0, base: int = 0):
    """Every camera sees every bird, in a camera-specific order, with track ids base+10c+bird."""
    rng = np.random.default_rng(order_seed)
    views, truth = {}, {}
    for c, name in enumerate(RIG.names):
        perm = rng.permutation(len(pose3d))
        views[name] = view(name, pose3d[perm], base + 10 * c + perm + 1)
        truth[name] = perm
    return views, truth


def test_clusters_are_the_birds_with_their_exact_poses():
    p = poses(CENTRES)
    views, truth = scene(p, order_seed=1)
    clusters = cluster_detections(RIG, views, IdentityConfig())
    assert len(clusters) == 3
    seen = set()
    for cl in clusters:
        assert sorted(cl.members) == RIG.names
        birds = {int(truth[c][j]) for c, j in cl.members.items()}
        assert len(birds) == 1  # all four detections show one bird
        bird = birds.pop()
        seen.add(bird)
        np.testing.assert_allclose(cl.pose, p[bird], atol=1e-6)
    assert seen == {0, 1, 2}


def test_a_bird_seen_by_two_cameras_is_a_two_view_cluster():
    p = poses(CENTRES)
    views, truth = scene(p, order_seed=2)
    for name in ("cam2", "cam3"):
        keep = truth[name] != 2
        views[name] = views[name].select(keep)
    clusters = cluster_detections(RIG, views, IdentityConfig())
    sizes = sorted(len(c.members) for c in clusters)
    assert sizes == [2, 4, 4]
    two = next(c for c in clusters if len(c.members) == 2)
    assert sorted(two.members) == ["cam0", "cam1"]


def test_clustering_needs_two_views_and_respects_allowed_mask():
    p = poses(CENTRES)
    views, _ = scene(p)
    assert cluster_detections(RIG, {"cam0": views["cam0"]}, IdentityConfig()) == []
    allowed = {n: np.zeros(len(d), bool) for n, d in views.items()}
    assert cluster_detections(RIG, views, IdentityConfig(), allowed) == []


def test_reprojection_cost_of_a_shifted_view_is_the_shift():
    p = poses(CENTRES)
    det = view("cam1", p, [1, 2, 3], shift_px=3.0)
    px, norm = reprojection_costs(RIG, "cam1", p, det, IdentityConfig())
    np.testing.assert_allclose(np.diag(px), 3.0 * np.sqrt(2), rtol=1e-9)
    wh = det.boxes[:, 2:] - det.boxes[:, :2]
    np.testing.assert_allclose(np.diag(norm), np.diag(px) / np.sqrt(wh.prod(axis=1)), rtol=1e-12)
    off = px[~np.eye(3, dtype=bool)]
    assert (off > 20).all()


founded: dict[int, int] = {}  # identity -> bird it was founded on


def predicted_for(ids, p):
    """A perfect smoother: each identity predicted exactly at its bird."""
    return np.stack([p[founded[int(i)]] for i in ids]) if len(ids) else np.zeros((0, 9, 3))


def run_frames(mgr: IdentityManager, p: np.ndarray, frames: int, swap_from: int | None = None):
    """Feed a static scene; from ``swap_from`` on, cam1's tracks of birds 0 and 1 are swapped."""
    results = []
    for f in range(frames):
        views = {
            name: view(name, p, 10 * c + np.arange(1, len(p) + 1))
            for c, name in enumerate(RIG.names)
        }
        if swap_from is not None and f >= swap_from:
            views["cam1"].track_ids[[0, 1]] = views["cam1"].track_ids[[1, 0]]
        t = f * 33_333_333
        a = mgr.associate(t, views, predicted_for(mgr.ids, p))
        for i in a.new_ids:
            # cam0 lists bird b at index b
            founded[i] = int(a.det_index[0, list(a.ids).index(i)])
        mgr.observe(a.ids, np.ones(len(a.ids), bool), t, predicted_for(a.ids, p))
        results.append(a)
    return results


@pytest.mark.parametrize("mode", ["first_frame", "reassociate"])
def test_first_frame_binds_one_track_per_camera(mode):
    founded.clear()
    p = poses(CENTRES)
    mgr = IdentityManager(RIG, IdentityConfig(mode=mode))
    a = run_frames(mgr, p, 1)[0]
    assert list(a.ids) == [1, 2, 3]
    assert sum(e.startswith("new id") for e in a.events) == 3
    assert sum(e.startswith("bound") for e in a.events) == 12
    kinds = [e.kind for e in a.events]
    assert kinds.count(IdentityEventKind.CREATED) == 3
    assert kinds.count(IdentityEventKind.BOUND) == 12
    assert all(e.ids in ((1,), (2,), (3,)) for e in a.events)
    table = mgr.table()
    for i in a.ids:
        bird = founded[int(i)]
        assert table[int(i)]["tracks"] == {f"cam{c}": 10 * c + bird + 1 for c in range(4)}


def test_switch_in_one_view_is_followed_by_first_frame_and_repaired_by_reassociation():
    cfg_switch = 5
    swapped_at = 4
    founded.clear()
    p = poses(CENTRES)
    paper = IdentityManager(RIG, IdentityConfig(mode="first_frame"))
    res = run_frames(paper, p, 12, swap_from=swapped_at)
    # The paper's method follows the swapped track ids: cam1 now feeds the wrong bird.
    last = res[-1]
    c1 = RIG.index("cam1")
    for m, i in enumerate(last.ids):
        if founded[int(i)] in (0, 1):
            assert last.det_index[c1, m] == 1 - founded[int(i)]
    assert all(not r.events for r in res[1:])

    founded.clear()
    ours = IdentityManager(RIG, IdentityConfig(mode="reassociate", switch_frames=cfg_switch))
    res = run_frames(ours, p, 12, swap_from=swapped_at)
    for r in res[swapped_at:]:
        # Triangulation input follows the reprojection at once.
        for m, i in enumerate(r.ids):
            assert r.det_index[c1, m] == founded[int(i)]
    quiet = res[swapped_at : swapped_at + cfg_switch - 1]
    assert all(not r.events for r in quiet)
    repair = res[swapped_at + cfg_switch - 1].events
    assert sum("(switch detected)" in e for e in repair) == 2
    assert sum(e.startswith("bound cam1:") for e in repair) == 2
    swapped = {0: 1, 1: 0, 2: 2}  # which track label bird b carries in cam1 after the swap
    for i, row in ours.table().items():
        assert row["tracks"]["cam1"] == 10 + swapped[founded[i]] + 1
    assert all(not r.events for r in res[swapped_at + cfg_switch :])


def test_an_event_is_its_text_with_a_kind_and_ids_and_survives_pickling():
    event = IdentityEvent(IdentityEventKind.RETIRED, "retired id 4 (unseen for 3.1 s)", [4])
    assert event == "retired id 4 (unseen for 3.1 s)" and str(event) == event.text
    assert type(str(event)) is str and event.ids == (4,)
    back = pickle.loads(pickle.dumps([event]))[0]
    assert (back.kind, back.text, back.ids) == (event.kind, event.text, event.ids)
    reset = reset_event("new rig calibration")
    assert reset.kind is IdentityEventKind.RESET and reset.ids == ()
    assert reset == "new rig calibration: all identities reset"
