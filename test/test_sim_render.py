"""Simulator rendering: what is drawn agrees with the visibility flags."""

from __future__ import annotations

import numpy as np
from test_sim_core import _two_birds_on_a_ray

from muppet3d_ros.core.camera import Rig
from muppet3d_ros.core.keypoints import BEAK, LEFT_EYE, NOSE, RIGHT_EYE
from muppet3d_ros.sim import body
from muppet3d_ros.sim.render import Renderer
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate
from muppet3d_ros.sim.visibility import OCCLUDED, VISIBLE, visibility


def _pixel(buffer: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """Buffer values at the pixels containing points ``uv`` (``(..., 2)``)."""
    ij = np.floor(uv).astype(int)
    return buffer[ij[..., 1], ij[..., 0]]


def _neighbourhood(buffer: np.ndarray, uv: np.ndarray) -> np.ndarray:
    """``(N, 9)`` buffer values of the 3x3 pixels around points ``uv`` (``(N, 2)``)."""
    ij = np.floor(uv).astype(int)
    d = np.array([(dx, dy) for dy in (-1, 0, 1) for dx in (-1, 0, 1)])
    x = np.clip(ij[:, None, 0] + d[:, 0], 0, buffer.shape[1] - 1)
    y = np.clip(ij[:, None, 1] + d[:, 1], 0, buffer.shape[0] - 1)
    return buffer[y, x]


def test_drawn_occlusion_one_bird_behind_another():
    cam, parts = _two_birds_on_a_ray()
    renderer = Renderer(Rig([cam]), 2, seed=0)
    one = body.BirdParts(parts.centers[0], parts.rotations[0], parts.axes[0])
    kp3 = body.keypoints(parts)
    kp2 = cam.project(kp3)[0]
    image, bird, depth = renderer.render_parts(0, one, np.array([True, True]), buffers=True)
    assert image.shape == (360, 640, 3) and image.dtype == np.uint8
    # Every keypoint of the far bird (index 1) shows the near bird (index 0).
    assert (_pixel(bird, kp2[1]) == 0).all()
    assert (_pixel(depth, kp2[1]) < cam.to_camera(kp3[0, 1])[:, 2] - 0.1).all()
    face = [BEAK, NOSE, LEFT_EYE, RIGHT_EYE]
    assert (_pixel(bird, kp2[0, face]) == 0).all()
    _, alone, _ = renderer.render_parts(0, one, np.array([False, True]), buffers=True)
    assert (_pixel(alone, kp2[1, face]) == 1).all()
    # The flags for the same scene say the same.
    vis = visibility(cam, kp3, kp2[None], parts, np.array([[True, True]]))[0]
    assert (vis[1] == OCCLUDED).all() and (vis[0, face] == VISIBLE).all()


def test_visibility_agrees_with_pixels_on_a_crowded_scene():
    seq = generate(Scenario(n_animals=10, duration_s=0.3, crowding=2.0, seed=5))
    renderer = Renderer(seq.rig, len(seq.ids), seed=5)
    agree_vis, agree_occ = [], []
    for t in (0, 8):
        for c in range(len(seq.rig)):
            _, bird, depth = renderer.render(seq, t, c, buffers=True)
            vis = seq.visibility[t, c]
            kp = seq.keypoints2d[t, c]
            own = np.broadcast_to(np.arange(len(seq.ids))[:, None], vis.shape)
            z = seq.rig[c].to_camera(seq.poses3d[t])[..., 2]
            v = vis == VISIBLE
            agree_vis.append((_neighbourhood(bird, kp[v]) == own[v][:, None]).any(1))
            o = vis == OCCLUDED
            agree_occ.append((_neighbourhood(depth, kp[o]) < z[o][:, None] - 0.002).any(1))
    vis_rate = np.concatenate(agree_vis).mean()
    occ_rate = np.concatenate(agree_occ).mean()
    # Beak and tail tips lie on silhouettes, so the pixel holding a visible keypoint
    # may show the floor; one of its 3x3 neighbours always shows the bird.
    assert vis_rate > 0.99, vis_rate
    assert occ_rate > 0.99, occ_rate


def test_rendering_is_deterministic():
    seq = generate(Scenario(n_animals=3, duration_s=0.1, seed=1))
    a = Renderer(seq.rig, 3, seed=1).render(seq, 1, 2)
    b = Renderer(seq.rig, 3, seed=1).render(seq, 1, 2)
    assert np.array_equal(a, b)
    assert a.std() > 10  # a textured floor and birds, not a flat image
