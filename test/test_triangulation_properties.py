"""Property tests: triangulation never raises on bad data and never invents points."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.triangulation import DEFAULT_MIN_CONFIDENCE, triangulate, triangulate_dlt

RIG = load_calibration(Path(__file__).resolve().parents[1] / "config" / "calibration_example.yaml")
C, N, K = len(RIG), 2, 3

any_float = st.floats(allow_nan=True, allow_infinity=True, width=64)
pixel_like = st.one_of(any_float, st.floats(-500, 2500))


@settings(max_examples=60, deadline=None)
@given(
    pixels=arrays(np.float64, (C, N, K, 2), elements=pixel_like),
    confidence=arrays(np.float64, (C, N, K), elements=st.one_of(any_float, st.floats(0, 1))),
    refine=st.booleans(),
)
def test_triangulate_any_input(pixels, confidence, refine) -> None:
    res = triangulate(RIG, pixels, confidence, refine=refine)
    assert res.points.shape == (N, K, 3) and res.used.shape == (C, N, K)
    solved = np.isfinite(res.points).all(axis=-1)
    # Either a finite point or all NaN, never inf or a partly filled point.
    assert (solved | np.isnan(res.points).all(axis=-1)).all()
    # A point exists exactly where at least two usable views were used.
    usable = np.isfinite(pixels).all(axis=-1) & np.isfinite(confidence)
    usable &= (confidence > 0) & (confidence >= DEFAULT_MIN_CONFIDENCE)
    assert (res.used <= usable).all()
    np.testing.assert_array_equal(res.num_views, res.used.sum(axis=0))
    np.testing.assert_array_equal(solved, res.num_views >= 2)
    assert np.isnan(res.reproj_error[~solved]).all()
    assert (res.reproj_error[solved] >= 0).all()


@settings(max_examples=60, deadline=None)
@given(
    xy=arrays(np.float64, (C, 4, 2), elements=any_float),
    weights=st.one_of(st.none(), arrays(np.float64, (C, 4), elements=any_float)),
)
def test_dlt_any_input(xy, weights) -> None:
    out = triangulate_dlt(RIG.extrinsics, xy, weights)
    assert out.shape == (4, 3)
    assert (np.isfinite(out).all(axis=1) | np.isnan(out).all(axis=1)).all()
    w = np.ones(xy.shape[:2]) if weights is None else weights
    views = (np.isfinite(xy).all(axis=-1) & np.isfinite(w) & (w > 0)).sum(axis=0)
    assert np.isnan(out[views < 2]).all()


@settings(max_examples=30, deadline=None)
@given(
    seen=arrays(np.bool_, (C, N, K)),
    points=arrays(np.float64, (N, K, 3), elements=st.floats(-1, 1)),
)
def test_missing_views_never_change_the_answer_on_exact_data(seen, points) -> None:
    pixels = RIG.project(points)
    pixels[~seen] = np.nan
    res = triangulate(RIG, pixels, np.ones((C, N, K)))
    enough = seen.sum(axis=0) >= 2
    np.testing.assert_allclose(res.points[enough], points[enough], atol=1e-6)
    assert np.isnan(res.points[~enough]).all()
