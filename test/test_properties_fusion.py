"""Property tests: fusion step, 3D smoothing and the synchroniser on arbitrary input never raise.

Views carry any float (NaN, inf, huge) in boxes, scores and keypoints, any
track ids, cameras outside the rig; stamps go back, repeat and jump. The
documented reactions are problems in the output and counters, not exceptions.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from ros_process import ROOT

from muppet3d_ros.bench.pose_filter import PoseFilter
from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.fusion import Fusion
from muppet3d_ros.core.keypoints import NUM_KEYPOINTS
from muppet3d_ros.core.sync import FrameSynchronizer

RIG = load_calibration(ROOT / "config" / "calibration_example.yaml")
ANY = st.floats(allow_nan=True, allow_infinity=True)
# Mostly plausible pixels so association and triangulation run, some anything at all.
PIXEL = st.one_of(st.floats(0, 640), st.floats(0, 640), ANY)
FAST = settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
MS = 1_000_000


@st.composite
def views(draw, stamp: int) -> dict[str, Detections]:
    out = {}
    for cam in draw(st.lists(st.sampled_from([*RIG.names, "camX"]), unique=True, max_size=5)):
        n = draw(st.integers(0, 3))
        out[cam] = Detections(
            draw(arrays(np.float64, (n, 4), elements=PIXEL)),
            draw(arrays(np.float64, (n,), elements=ANY)),
            draw(arrays(np.float64, (n, NUM_KEYPOINTS, 3), elements=PIXEL)),
            draw(arrays(np.int64, (n,), elements=st.integers(-1, 5))),
            draw(arrays(np.bool_, (n,), elements=st.booleans())),
            stamp_ns=stamp,
            camera=cam,
        )
    return out


@FAST
@given(data=st.data(), mode=st.sampled_from(["reassociate", "first_frame"]))
def test_fusion_step_on_any_views(data, mode) -> None:
    fusion = Fusion(RIG)
    fusion.config.identity = type(fusion.config.identity)(mode=mode)
    fusion.identity.config = fusion.config.identity
    stamps = data.draw(st.lists(st.integers(0, 10**12), min_size=1, max_size=8))
    for stamp in stamps:
        out = fusion.step(SimpleNamespace(stamp_ns=stamp, views=data.draw(views(stamp))))
        m = len(out.ids)
        assert out.keypoints.shape == (m, NUM_KEYPOINTS, 3)
        assert len(np.unique(out.ids)) == m
        assert np.all(out.num_views >= 0)
        assert set(out.state.tolist()) <= {0, 1, 2}
        assert out.stamp_ns == stamp


@FAST
@given(
    steps=st.lists(
        st.tuples(
            st.integers(-(10**12), 10**12),
            st.one_of(st.none(), arrays(np.float64, (NUM_KEYPOINTS, 3), elements=ANY)),
            st.one_of(st.none(), arrays(np.float64, (NUM_KEYPOINTS,), elements=ANY)),
        ),
        min_size=1,
        max_size=10,
    )
)
def test_pose_filter_on_any_measurements(steps) -> None:
    f = PoseFilter()
    for stamp, measurement, confidence in steps:
        out = f.step(stamp, measurement, confidence)
        assert out.keypoints.shape == (NUM_KEYPOINTS, 3)
        assert not np.isinf(out.keypoints).any()  # missing is NaN, never inf


@FAST
@given(
    pushes=st.lists(
        st.tuples(
            st.sampled_from([*RIG.names, "camX", ""]),
            st.integers(-(2**62), 2**62),  # any stamp: back, forward, repeated
            st.integers(0, 50),  # receive delay (ms)
        ),
        max_size=40,
    )
)
def test_synchroniser_on_any_stamps(pushes) -> None:
    sync = FrameSynchronizer(
        RIG.names, slop_ns=10 * MS, deadline_ns=100 * MS, stale_timeout_ns=1000 * MS
    )
    now = 0
    for cam, stamp, delay in pushes:
        now += delay * MS
        det = Detections.empty(stamp_ns=stamp, camera=cam)
        for fs in sync.push(det, now) + sync.poll(now):
            assert set(fs.views) <= set(RIG.names)
    sync.staleness_s(now)
    sync.live_cameras(now)
    sync.pop_events()
