"""Triangulation against known answers."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from scipy.optimize import least_squares

from muppet3d_ros.bench.triangulation import outlier_case_4k, triangulate_pointwise_loop
from muppet3d_ros.core import jit
from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.triangulation import (
    _gauss_newton,
    triangulate,
    triangulate_dlt,
)

EXAMPLE = Path(__file__).resolve().parents[1] / "config" / "calibration_example.yaml"


@pytest.fixture(scope="module")
def rig():
    return load_calibration(EXAMPLE)


def _scene(rig, n: int, seed: int):
    rng = np.random.default_rng(seed)
    X = rng.uniform([-0.6, -0.6, 0.0], [0.6, 0.6, 0.8], size=(n, 9, 3))
    px = rig.project(X)
    assert np.isfinite(px).all() and all(c.in_image(px[i]).all() for i, c in enumerate(rig))
    return rng, X, px


def _undistorted(rig, px):
    return np.stack([c.undistort(px[i].reshape(-1, 2)) for i, c in enumerate(rig)])


def test_exact_projections_with_distortion_come_back_to_1e9(rig) -> None:
    assert np.abs(rig[0].dist).max() > 0.1  # distortion is really exercised
    _, X, px = _scene(rig, 10, 0)
    res = triangulate(rig, px, np.ones(px.shape[:3]))
    np.testing.assert_allclose(res.points, X, rtol=0, atol=1e-9)
    assert (res.num_views == 4).all() and res.used.all()
    assert np.nanmax(res.reproj_error) < 1e-6
    dlt = triangulate_dlt(rig.extrinsics, _undistorted(rig, px))
    np.testing.assert_allclose(dlt, X.reshape(-1, 3), rtol=0, atol=1e-9)


def test_robust_equals_plain_dlt_on_exact_input(rig) -> None:
    _, _, px = _scene(rig, 10, 1)
    conf = np.random.default_rng(2).uniform(0.3, 1.0, size=px.shape[:3])
    robust = triangulate(rig, px, conf).points.reshape(-1, 3)
    plain = triangulate_dlt(rig.extrinsics, _undistorted(rig, px))
    np.testing.assert_allclose(robust, plain, rtol=0, atol=1e-6)


def test_loop_baseline_equals_batched(rig) -> None:
    rng, _, px = _scene(rig, 5, 3)
    xy = _undistorted(rig, px + rng.normal(scale=3.0, size=px.shape))
    w = rng.uniform(0.1, 1.0, size=xy.shape[:2])
    w[0, :7] = 0.0
    xy[1, 3:9] = np.nan
    np.testing.assert_allclose(
        triangulate_pointwise_loop(rig.extrinsics, xy, w),
        triangulate_dlt(rig.extrinsics, xy, w),
        rtol=0,
        atol=1e-9,
    )


def test_outlier_views_are_rejected(rig) -> None:
    rng, X, px = _scene(rig, 100, 4)
    noisy = px + rng.normal(scale=2.0, size=px.shape)
    outlier = rng.random(px.shape[:3]) < 0.1
    magnitude = rng.uniform(50, 200, size=px.shape[:3])
    angle = rng.uniform(0, 2 * np.pi, size=px.shape[:3])
    kick = np.stack([magnitude * np.cos(angle), magnitude * np.sin(angle)], axis=-1)
    noisy[outlier] += kick[outlier]
    conf = np.ones(px.shape[:3])

    def rmse(points):
        return float(np.sqrt(np.mean(np.sum((points - X) ** 2, axis=-1))))

    plain = rmse(triangulate_dlt(rig.extrinsics, _undistorted(rig, noisy)).reshape(X.shape))
    res = triangulate(rig, noisy, conf, reproj_gate_px=20.0, gate_reference_width=0)
    robust = rmse(res.points)
    print(f"\nRMSE plain all-view DLT {plain * 1000:.1f} mm, robust {robust * 1000:.1f} mm")
    assert robust <= 0.7 * plain
    # Points with a single outlier view are as good as clean ones: that view is dropped.
    single = outlier.sum(axis=0) == 1
    err = np.linalg.norm(res.points - X, axis=-1)
    assert np.median(err[single]) < 0.01
    assert not res.used[outlier & single[None]].any()
    assert (res.num_views[single] == 3).all()


def test_confidence_weights_and_threshold(rig) -> None:
    _, X, px = _scene(rig, 1, 5)
    shifted = px.copy()
    shifted[0] += 15.0  # within the gate, so only the weighting can limit its pull
    conf = np.ones(px.shape[:3])
    even = triangulate(rig, shifted, conf, refine=False).points
    conf[0] = 0.2
    weighted = triangulate(rig, shifted, conf, refine=False).points
    e_even = np.linalg.norm(even - X, axis=-1)
    e_weighted = np.linalg.norm(weighted - X, axis=-1)
    assert (e_weighted < 0.5 * e_even).all()
    dropped = triangulate(rig, shifted, conf, min_confidence=0.5)
    np.testing.assert_allclose(dropped.points, X, atol=1e-9)
    assert not dropped.used[0].any() and (dropped.num_views == 3).all()


def test_weight_floor_keeps_hidden_views_in_play(rig) -> None:
    # A keypoint hidden in three views (confidence 0.01, still placed well) and
    # seen but 8 px off in one (0.3): raw weights (30:1) let that view decide it.
    # The prior weights alone, without the frame's own bound and weights.
    prior_only = {"learn_weights": False, "outlier_scale": 0.0}
    rng, X, px = _scene(rig, 1, 8)
    noisy = px + rng.normal(0, 0.5, px.shape)
    noisy[0] += 8.0
    conf = np.full(px.shape[:3], 0.01)
    conf[0] = 0.3
    raw = triangulate(rig, noisy, conf, weight_floor=0.0, **prior_only).points
    floored = triangulate(rig, noisy, conf, **prior_only).points
    e_raw = np.linalg.norm(raw - X, axis=-1)
    e_floored = np.linalg.norm(floored - X, axis=-1)
    assert np.median(e_floored) < 0.8 * np.median(e_raw)
    # The floor is a lower bound on the weights, nothing else.
    np.testing.assert_allclose(
        floored,
        triangulate(rig, noisy, np.maximum(conf, 0.1), weight_floor=0.0, **prior_only).points,
        atol=1e-9,
    )
    with pytest.raises(ValueError, match="weight_floor"):
        triangulate(rig, noisy, conf, weight_floor=1.5)


def test_the_gate_scales_with_each_cameras_image_width(rig) -> None:
    # 1920-wide cameras: the default 10 px gate for 640-wide images is 30 px here.
    assert {c.width for c in rig} == {1920}
    _, X, px = _scene(rig, 1, 9)
    off = px.copy()
    off[0, 0, :4, 0] += 25.0  # within 30 px, beyond 10
    off[0, 0, 4:, 0] += 90.0  # beyond both, even split over a pair of views
    scaled = triangulate(rig, off, np.ones(px.shape[:3]))
    assert scaled.used[0, 0, :4].all() and not scaled.used[0, 0, 4:].any()
    fixed = triangulate(rig, off, np.ones(px.shape[:3]), gate_reference_width=0)
    assert not fixed.used[0].any() and fixed.used[1:].all()
    np.testing.assert_allclose(fixed.points, X, atol=1e-9)
    with pytest.raises(ValueError, match="gate"):
        triangulate(rig, off, np.ones(px.shape[:3]), reproj_gate_px=0.0)


def test_too_few_views_give_nan(rig) -> None:
    _, X, px = _scene(rig, 2, 6)
    px = px.copy()
    conf = np.ones(px.shape[:3])
    px[1:, 0, 0] = np.nan  # one view left
    conf[:, 0, 1] = 0.0  # no view
    conf[2:, 0, 2] = np.nan  # two views left, but three demanded below
    res = triangulate(rig, px, conf, min_views=3)
    assert np.isnan(res.points[0, :3]).all()
    assert (res.num_views[0, :3] == 0).all() and not res.used[:, 0, :3].any()
    assert np.isnan(res.reproj_error[0, :3]).all()
    np.testing.assert_allclose(res.points[0, 3:], X[0, 3:], atol=1e-9)
    np.testing.assert_allclose(res.points[1], X[1], atol=1e-9)
    two = triangulate(rig, px, conf)
    np.testing.assert_allclose(two.points[0, 2], X[0, 2], atol=1e-9)
    assert two.num_views[0, 2] == 2


def test_bad_shapes_raise_clear_errors(rig) -> None:
    with pytest.raises(ValueError, match=r"expected \(4, N, K, 2\)"):
        triangulate(rig, np.zeros((3, 1, 9, 2)), np.ones((3, 1, 9)))
    with pytest.raises(ValueError, match="confidence has shape"):
        triangulate(rig, np.zeros((4, 1, 9, 2)), np.ones((4, 9)))
    with pytest.raises(ValueError, match="at least 2 views"):
        triangulate(rig, np.zeros((4, 1, 9, 2)), np.ones((4, 1, 9)), min_views=1)
    with pytest.raises(ValueError, match="expected \\(C, 3, 4\\)"):
        triangulate_dlt(np.zeros((4, 4, 4)), np.zeros((4, 1, 2)))
    with pytest.raises(ValueError, match="weights have shape"):
        triangulate_dlt(rig.extrinsics, np.zeros((4, 2, 2)), np.ones((4, 3)))
    with pytest.raises(ValueError, match="NaN or inf"):
        triangulate_dlt(np.full((2, 3, 4), np.nan), np.zeros((2, 1, 2)))


def test_batched_dlt_equals_per_point_svd_on_noisy_partial_views(rig) -> None:
    rng, _, px = _scene(rig, 50, 11)
    xy = _undistorted(rig, px + rng.normal(scale=2.0, size=px.shape))
    w = rng.uniform(0.0, 1.0, size=xy.shape[:2])
    w[rng.random(w.shape) < 0.3] = 0.0  # many points left with two or three views
    loop = triangulate_pointwise_loop(rig.extrinsics, xy, w)
    batched = triangulate_dlt(rig.extrinsics, xy, w)
    np.testing.assert_array_equal(np.isnan(loop), np.isnan(batched))
    assert np.isfinite(batched).all(axis=1).sum() > 400
    np.testing.assert_allclose(batched, loop, rtol=0, atol=1e-9)


def test_the_frames_own_bound_drops_views_inside_the_fixed_gate() -> None:
    # 4K, 5 % of the views 50 px off: inside the 60 px gate, far outside the noise.
    errors = outlier_case_4k(seed=5, frames=6)
    assert np.percentile(errors["robust"], 95) <= np.percentile(errors["paper"], 95)
    assert np.percentile(errors["robust"], 95) < 10.0


def _learned_weight_scene(rig, noisy_low: bool):
    """Ten animals in four views; 30 % of the views at confidence 0.1, 4 px off
    (``noisy_low``) or as well placed as the rest."""
    rng, X, px = _scene(rig, 10, 11)
    low = rng.random(px.shape[:3]) < 0.3
    sigma = np.where(low & noisy_low, 4.0, 0.7)
    noisy = px + rng.normal(size=px.shape) * sigma[..., None]
    return X, noisy, np.where(low, 0.1, 0.9)


def test_weights_follow_what_the_confidence_is_worth(rig) -> None:
    # Low confidences that mark bad points: learned weights beat equal ones.
    X, noisy, conf = _learned_weight_scene(rig, noisy_low=True)
    learned = triangulate(rig, noisy, conf, weight_floor=0.01).points
    equal = triangulate(rig, noisy, np.ones_like(conf)).points
    e_learned = np.linalg.norm(learned - X, axis=-1)
    e_equal = np.linalg.norm(equal - X, axis=-1)
    assert np.median(e_learned) < 0.8 * np.median(e_equal)
    # Low confidences that mean nothing: learned weights are as good as equal ones,
    # where trusting the raw confidence loses accuracy.
    X, noisy, conf = _learned_weight_scene(rig, noisy_low=False)
    learned = triangulate(rig, noisy, conf, weight_floor=0.01).points
    equal = triangulate(rig, noisy, np.ones_like(conf)).points
    raw = triangulate(rig, noisy, conf, weight_floor=0.01, learn_weights=False).points
    med = {
        k: np.median(np.linalg.norm(v - X, axis=-1))
        for k, v in {"learned": learned, "equal": equal, "raw": raw}.items()
    }
    assert med["learned"] < 1.05 * med["equal"] and med["learned"] < med["raw"]


def _refinement_case(rig, seed: int):
    """Noisy normalised views of 40 points, a quarter of the views unused, starts 2 cm off."""
    rng, X, px = _scene(rig, 5, seed)
    X = X.reshape(-1, 3)
    xy = _undistorted(rig, px + rng.normal(scale=2.0, size=px.shape)).reshape(len(rig), -1, 2)
    sw = rng.uniform(0.3, 1.0, size=xy.shape[:2]) * 500.0
    sw[rng.random(sw.shape) < 0.25] = 0.0
    sw[:2] = np.maximum(sw[:2], 100.0)  # every point keeps two views
    start = X + rng.normal(scale=0.02, size=X.shape)
    return start, xy, sw


def test_refinement_reaches_the_weighted_least_squares_optimum(rig) -> None:
    start, xy, sw = _refinement_case(rig, 11)
    a = rig.arrays
    ours = _gauss_newton(start, xy, sw, a.R, a.t, 20, 1e-12)
    for m in range(len(start)):
        on = sw[:, m] > 0

        def residuals(X, m=m, on=on):
            pc = a.R[on] @ X + a.t[on]
            return ((pc[:, :2] / pc[:, 2:] - xy[on, m]) * sw[on, m, None]).ravel()

        ref = least_squares(residuals, start[m], x_scale="jac", xtol=1e-14, ftol=1e-14).x
        np.testing.assert_allclose(ours[m], ref, rtol=0, atol=1e-8)


def test_compiled_refinement_equals_the_python_it_is_written_in(rig, monkeypatch) -> None:
    start, xy, sw = _refinement_case(rig, 12)
    # Degenerate points come back as they went in: no usable view, a view at depth 0,
    # a NaN start.
    sw[:, 0] = 0.0
    a = rig.arrays
    start[1] = -(a.R[0].T @ a.t[0])  # camera 0's centre: depth 0 in that view
    start[2] = np.nan
    compiled = _gauss_newton(start, xy, sw, a.R, a.t, 3, 1e-4)
    np.testing.assert_array_equal(compiled[:3], start[:3])
    assert np.isfinite(compiled[3:]).all()
    # The same source through the decorator as it is where numba is not installed.
    source = getattr(_gauss_newton, "py_func", None) or _gauss_newton.__wrapped__
    monkeypatch.setattr(jit, "numba", None)
    interpreted = jit.kernel()(source)(start, xy, sw, a.R, a.t, 3, 1e-4)
    np.testing.assert_allclose(compiled, interpreted, rtol=0, atol=1e-12)


def test_without_a_writable_cache_the_kernels_compile_in_each_process() -> None:
    pytest.importorskip("numba")
    # A locator that finds no place for this source: numba's error where no cache
    # directory is writable (a read-only install without a home).
    env = {**os.environ, "NUMBA_CACHE_LOCATOR_CLASSES": "ZipCacheLocator"}
    code = (
        "import numpy as np\n"
        "from muppet3d_ros.core.triangulation import _gauss_newton\n"
        "R = np.eye(3)[None].repeat(2, 0); t = np.array([[0, 0, 2.0], [-0.5, 0, 2.0]])\n"
        "xy = np.array([[[0.05, 0.0]], [[-0.2, 0.0]]])\n"
        "X = _gauss_newton(np.array([[0.0, 0.0, 0.0]]), xy, np.ones((2, 1)), R, t, 5, 1e-9)\n"
        "assert np.allclose(X, [[0.1, 0.0, 0.0]]), X\n"
    )
    subprocess.run([sys.executable, "-c", code], env=env, check=True, timeout=300)
