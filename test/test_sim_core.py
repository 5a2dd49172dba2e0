"""Simulator core: rig, motion, ground truth, visibility, noise (no rendering, no files)."""

from __future__ import annotations

import numpy as np
import pytest

from muppet3d_ros.core.camera import Camera
from muppet3d_ros.core.keypoints import BEAK, BOTTOM_KEEL, INDEX, LEFT_EYE, NOSE, RIGHT_EYE, TAIL
from muppet3d_ros.sim import body
from muppet3d_ros.sim.motion import overlap_depth
from muppet3d_ros.sim.noise import DetectionNoise, noisy_sequence
from muppet3d_ros.sim.rig import ARENA_HALF, look_at_rotation, make_rig
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate
from muppet3d_ros.sim.visibility import OCCLUDED, OUTSIDE, VISIBLE, visibility


@pytest.fixture(scope="module")
def seq():
    return generate(Scenario(n_animals=10, duration_s=4.0, crowding=1.5, seed=3))


def test_rig_looks_at_the_arena():
    rig = make_rig(4, 640, 360, seed=0)
    assert rig.names == ["cam0", "cam1", "cam2", "cam3"]
    assert [c.frame_id for c in rig] == [f"cam{k}_optical_frame" for k in range(4)]
    centre = rig.project(np.array([0.0, 0.0, 0.1]))
    assert np.all(np.abs(centre - [320, 180]) < 40)
    for cam in rig:
        assert np.allclose(cam.R @ cam.R.T, np.eye(3), atol=1e-12)
        assert 1.2 < cam.center[2] < 1.8
        assert np.count_nonzero(cam.dist[:5]) == 5 and np.all(np.abs(cam.dist) < 0.1)
        # The arena corners at floor level are in front of every camera.
        corners = np.array([[sx, sy, 0] for sx in (-1, 1) for sy in (-1, 1)]) * [*ARENA_HALF, 0]
        assert np.all(cam.to_camera(corners)[:, 2] > 0)


def test_body_length_and_keypoint_order(seq):
    p = seq.poses3d
    length = np.linalg.norm(p[..., BEAK, :] - p[..., TAIL, :], axis=-1)
    assert 0.27 < np.median(length) < 0.36
    # Eyes: left eye on the bird's left (positive y in the body frame).
    fwd = np.stack([np.cos(seq.motion.heading), np.sin(seq.motion.heading)], -1)
    left = np.stack([-fwd[..., 1], fwd[..., 0]], -1)
    side = np.einsum("tai,tai->ta", p[..., LEFT_EYE, :2] - p[..., RIGHT_EYE, :2], left)
    assert np.all(side > 0)
    assert np.all(p[..., NOSE, 2] > p[..., BOTTOM_KEEL, 2] - 0.1)


def test_no_interpenetration_and_inside_arena(seq):
    m = seq.motion
    for t in range(seq.n_frames):
        head_xy = seq.parts.centers[t, :, body.PART["head"], :2]
        c, r = body.footprint_discs(m.position[t], m.heading[t], head_xy, m.scale)
        assert overlap_depth(c, r, seq.present[t]).max() < 0
    assert np.all(np.abs(seq.poses3d[..., :2]) <= ARENA_HALF)
    # Stronger: no surface point of one bird lies inside an ellipsoid of another.
    rng = np.random.default_rng(0)
    dirs = rng.normal(size=(40, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    for t in range(0, seq.n_frames, 6):
        parts = body.BirdParts(seq.parts.centers[t], seq.parts.rotations[t], seq.parts.axes[t])
        pts = np.stack(
            [body.surface_point(parts, np.full(40, k), dirs) for k in range(body.NUM_PARTS)],
            axis=1,
        ).reshape(len(seq.ids), -1, 3)  # (A, P*40, 3)
        local = np.einsum(
            "bpji,abpnj->abpni",
            parts.rotations,
            pts[:, None, None] - parts.centers[None, :, :, None],
        )
        inside = (np.sum((local / parts.axes[None, :, :, None]) ** 2, -1) < 1).any(axis=(2, 3))
        np.fill_diagonal(inside, False)
        assert not inside.any(), f"frame {t}: birds interpenetrate"


def test_birds_move_and_behave(seq):
    step = np.linalg.norm(np.diff(seq.motion.position, axis=0), axis=-1) * seq.scenario.fps
    assert 0.03 < step.mean() < 0.35 and step.max() < 1.0
    assert len(np.unique(seq.motion.behaviour)) >= 3


def test_ground_truth_2d_is_the_projection(seq):
    for c, cam in enumerate(seq.rig):
        assert np.array_equal(seq.keypoints2d[:, c], cam.project(seq.poses3d), equal_nan=True)
    in_view = seq.visibility != OUTSIDE
    kp = seq.keypoints2d
    assert np.all(kp[in_view] >= 0) and np.all(kp[in_view] < [640, 360])
    has_box = np.isfinite(seq.boxes[..., 0])
    assert np.array_equal(has_box, in_view.any(-1))
    inside_box = (kp >= seq.boxes[..., None, :2]) & (kp <= seq.boxes[..., None, 2:])
    assert np.all(inside_box[in_view])
    assert 0.3 < (seq.visibility == VISIBLE).mean() < 0.8


def test_entries_exits_absences_and_dropouts():
    sc = Scenario(
        n_animals=3,
        duration_s=2.0,
        entries=[(2, 0.5, 1.5)],
        absences=[(3, 0.2, 0.6), (3, 1.0, 1.8)],
        dropouts=[("cam1", 1.0, 1.5)],
    )
    s = generate(sc)
    t = s.times_s
    assert np.array_equal(s.present[:, 1], (t >= 0.5) & (t < 1.5))
    away = ((t >= 0.2) & (t < 0.6)) | ((t >= 1.0) & (t < 1.8))
    assert np.array_equal(s.present[:, 2], ~away)
    assert s.present[:, 0].all()
    # It walked on while out of sight: it comes back where it went, not where it left.
    left, back = np.flatnonzero(away)[0] - 1, np.flatnonzero(~away & (t > 0.6))[0]
    assert np.abs(s.poses3d[back, 2] - s.poses3d[left, 2]).max() > 0.01
    assert np.isnan(s.poses3d[~s.present]).all() and np.isfinite(s.poses3d[s.present]).all()
    assert (s.visibility[~s.present[:, None, :].repeat(4, 1)] == OUTSIDE).all()
    assert np.array_equal(s.camera_active[:, 1], ~((t >= 1.0) & (t < 1.5)))
    det = noisy_sequence(s)
    assert all(len(det[k][1]) == 0 for k in np.flatnonzero(~s.camera_active[:, 1]))
    with pytest.raises(ValueError, match=r"ids are 1\.\.3"):
        Scenario(n_animals=3, entries=[(4, 0.0, 1.0)])
    with pytest.raises(ValueError, match="absence for animal 1: start 2"):
        Scenario(n_animals=3, absences=[(1, 2.0, 1.0)])
    with pytest.raises(ValueError, match="cam9"):
        Scenario(dropouts=[("cam9", 0.0, 1.0)])


def test_stamp_jitter():
    s = generate(Scenario(n_animals=1, duration_s=1.0, stamp_jitter_s=0.002))
    assert s.camera_stamps_ns.shape == (30, 4)
    dev = (s.camera_stamps_ns - s.stamps_ns[:, None]) / 1e9
    assert 0.001 < dev.std() < 0.003
    expected = Scenario().start_ns + np.round(np.arange(30) / 30 * 1e9).astype(np.int64)
    assert np.array_equal(s.stamps_ns, expected)


def _two_birds_on_a_ray():
    """A camera 0.15 m above the floor looking along +x; birds at x=1.0 and x=1.5 facing it."""
    R = look_at_rotation(np.array([0.0, 0.0, 0.15]), np.array([2.0, 0.0, 0.15]))
    cam = Camera(
        "low", 640, 360, [[400, 0, 320], [0, 400, 180], [0, 0, 1]], [], R, -R @ [0, 0, 0.15]
    )
    position = np.array([[[1.0, 0.0], [1.5, 0.0]]])
    heading = np.full((1, 2), np.pi)
    parts = body.build_parts(
        position,
        heading,
        np.broadcast_to(body.HEAD_REST, (1, 2, 3)),
        np.zeros((1, 2)),
        np.zeros((1, 2)),
        np.ones((1, 2)),
    )
    return cam, parts


def test_occlusion_one_bird_behind_another():
    cam, parts = _two_birds_on_a_ray()
    kp3 = body.keypoints(parts)
    kp2 = cam.project(kp3)
    both = visibility(cam, kp3, kp2, parts, np.array([[True, True]]))[0]
    near, far = both
    # The near bird hides every keypoint of the far one.
    assert (far == OCCLUDED).all()
    # The near bird faces the camera: its face and breast are visible, its tail hidden by itself.
    for k in (BEAK, NOSE, LEFT_EYE, RIGHT_EYE, INDEX["bp_topKeel"]):
        assert near[k] == VISIBLE, k
    assert near[TAIL] == OCCLUDED
    # Without the near bird, the far bird's face shows again (same geometry, same self-occlusion).
    alone = visibility(cam, kp3, kp2, parts, np.array([[False, True]]))[0, 1]
    for k in (BEAK, NOSE, LEFT_EYE, RIGHT_EYE, INDEX["bp_topKeel"]):
        assert alone[k] == VISIBLE, k
    assert alone[TAIL] == OCCLUDED
    assert (both[0] == visibility(cam, kp3, kp2, parts, np.array([[True, False]]))[0, 0]).all()


def test_deterministic_from_seed():
    a = generate(Scenario(n_animals=4, duration_s=1.0, seed=7))
    b = generate(Scenario(n_animals=4, duration_s=1.0, seed=7))
    c = generate(Scenario(n_animals=4, duration_s=1.0, seed=8))
    assert np.array_equal(a.poses3d, b.poses3d) and np.array_equal(a.visibility, b.visibility)
    assert not np.allclose(a.poses3d, c.poses3d)
    da, db = noisy_sequence(a), noisy_sequence(b)
    for fa, fb in zip(da, db, strict=True):
        for x, y in zip(fa, fb, strict=True):
            assert np.array_equal(x.keypoints, y.keypoints, equal_nan=True)
            assert np.array_equal(x.boxes, y.boxes)


def test_noise_matches_its_calibration(seq):
    noise = DetectionNoise(
        outlier_rate=0.0, swap_rate=0.0, false_positives=0.0, miss_rate=0.0, occluded_miss_rate=0.0
    )
    dets = noisy_sequence(seq, noise, seed=1)
    errs, confs = [], []
    for t in range(seq.n_frames):
        for c in range(len(seq.rig)):
            gt = seq.gt_detections(t, c)
            d = dets[t][c]
            assert len(d) == len(gt)
            # Match by box centre (detections come out shuffled).
            cg = (gt.boxes[:, :2] + gt.boxes[:, 2:]) / 2
            cd = (d.boxes[:, :2] + d.boxes[:, 2:]) / 2
            j = np.argmin(np.linalg.norm(cg[:, None] - cd[None], axis=-1), axis=1)
            vis = gt.keypoints[..., 2] == 1
            e = np.linalg.norm(d.keypoints[j, :, :2] - gt.keypoints[..., :2], axis=-1)
            errs.append(e[vis])
            confs.append(d.keypoints[j, :, 2][vis])
    err, conf = np.concatenate(errs), np.concatenate(confs)
    expected = 5.0 * 640 / 3840
    assert abs(np.median(err) - expected) < 0.1 * expected
    # Confidence is informative: larger errors, lower confidence.
    assert np.corrcoef(err, conf)[0, 1] < -0.2


def test_noise_outliers_misses_false_positives(seq):
    dets = noisy_sequence(seq, DetectionNoise(false_positives=1.0, occluded_miss_rate=0.5))
    n_gt = np.isfinite(seq.boxes[..., 0]).sum()
    n_det = sum(len(d) for f in dets for d in f)
    n_frames = seq.n_frames * len(seq.rig)
    # About one false positive per image, and some misses.
    assert n_gt - 0.3 * n_gt < n_det - n_frames < n_gt
    assert all((d.track_ids == -1).all() for f in dets for d in f)


def _errors_and_confidences(seq, noise):
    """Per in-image keypoint of every detected animal: pixel error and confidence."""
    dets = noisy_sequence(seq, noise, seed=2)
    errs, confs = [], []
    for t in range(0, seq.n_frames, 4):
        for c in range(len(seq.rig)):
            gt, d = seq.gt_detections(t, c), dets[t][c]
            cg = (gt.boxes[:, :2] + gt.boxes[:, 2:]) / 2
            cd = (d.boxes[:, :2] + d.boxes[:, 2:]) / 2
            j = np.argmin(np.linalg.norm(cg[:, None] - cd[None], axis=-1), axis=1)
            inside = np.isfinite(gt.keypoints[..., 0])
            e = np.linalg.norm(d.keypoints[j, :, :2] - gt.keypoints[..., :2], axis=-1)
            errs.append(e[inside])
            confs.append(d.keypoints[j, :, 2][inside])
    return np.concatenate(errs), np.concatenate(confs)


def test_confidence_modes_mean_different_things(seq):
    exact = dict(
        outlier_rate=0.0, swap_rate=0.0, false_positives=0.0, miss_rate=0.0, occluded_miss_rate=0.0
    )
    err, conf = _errors_and_confidences(seq, DetectionNoise(**exact))
    low, high = conf < 0.3, conf > 0.7
    visibility_ratio = np.median(err[low]) / np.median(err[high])
    err, conf = _errors_and_confidences(seq, DetectionNoise(confidence="error", **exact))
    low, high = conf < 0.3, conf > 0.7
    # Error: a low confidence marks a point much farther off than it does for visibility.
    assert low.mean() > 0.05
    assert np.median(err[low]) / np.median(err[high]) > 1.25 * visibility_ratio
    with pytest.raises(ValueError, match="confidence mode"):
        DetectionNoise(confidence="guess")
