"""Property tests: message conversion never raises on arbitrary finite or non-finite content."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays
from std_msgs.msg import Header

from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES, NUM_KEYPOINTS
from muppet3d_ros.messages import detections_from_msg
from muppet3d_ros.msg import Detection2D, Detection2DArray, Keypoint2D
from muppet3d_ros.nodes.convert import detections_to_msg
from muppet3d_ros.nodes.fusion_msgs import identity_table_to_msg, markers_to_msg, poses_to_msg

F32 = st.floats(width=32, allow_nan=True, allow_infinity=True)
ANY = st.floats(allow_nan=True, allow_infinity=True)
NAMES = st.one_of(
    st.just(list(KEYPOINT_NAMES)),
    st.just(list(reversed(KEYPOINT_NAMES))),
    st.lists(st.sampled_from([*KEYPOINT_NAMES, "wing", ""]), max_size=12),
)
FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


@st.composite
def messages(draw) -> Detection2DArray:
    msg = Detection2DArray(camera_name=draw(st.sampled_from(["cam0", "", "cam 9"])))
    msg.header.stamp.sec = draw(st.integers(0, 2**31 - 1))
    msg.header.stamp.nanosec = draw(st.integers(0, 999_999_999))
    msg.image_width, msg.image_height = draw(st.integers(0, 4096)), draw(st.integers(0, 4096))
    msg.keypoint_names = draw(NAMES)
    for _ in range(draw(st.integers(0, 4))):
        n = draw(st.sampled_from([NUM_KEYPOINTS, NUM_KEYPOINTS, 0, 5, 12]))
        msg.detections.append(
            Detection2D(
                x1=draw(F32),
                y1=draw(F32),
                x2=draw(F32),
                y2=draw(F32),
                score=draw(F32),
                keypoints=[
                    Keypoint2D(x=draw(F32), y=draw(F32), confidence=draw(F32)) for _ in range(n)
                ],
                track_id=draw(st.integers(-(2**63), 2**63 - 1)),
                track_confirmed=draw(st.booleans()),
            )
        )
    return msg


@FAST
@given(msg=messages())
def test_detections_from_any_message_reports_instead_of_raising(msg) -> None:
    det, problems = detections_from_msg(msg)
    kept = len(det)
    good_shape = sum(len(d.keypoints) == NUM_KEYPOINTS for d in msg.detections)
    assert kept <= good_shape
    # every detection is either kept or named in a problem (never a silent drop)
    assert kept == len(msg.detections) or problems
    assert det.keypoints.shape == (kept, NUM_KEYPOINTS, 3)
    back = detections_to_msg(det, msg.header)
    assert len(back.detections) == kept and list(back.keypoint_names) == list(KEYPOINT_NAMES)


@FAST
@given(
    n=st.integers(0, 4),
    values=st.data(),
)
def test_detections_to_msg_and_back_keeps_float32_values(n, values) -> None:
    boxes = values.draw(arrays(np.float64, (n, 4), elements=F32))
    scores = values.draw(arrays(np.float64, (n,), elements=F32))
    kp = values.draw(arrays(np.float64, (n, NUM_KEYPOINTS, 3), elements=F32))
    ids = values.draw(arrays(np.int64, (n,), elements=st.integers(-1, 2**40)))
    det = Detections(
        boxes, scores, kp, ids, np.ones(n, bool), stamp_ns=5, camera="cam0", image_size=(64, 48)
    )
    back, problems = detections_from_msg(detections_to_msg(det, Header()))
    assert problems == []
    np.testing.assert_array_equal(back.boxes, boxes.astype(np.float32))
    np.testing.assert_array_equal(back.keypoints, kp.astype(np.float32))
    np.testing.assert_array_equal(back.track_ids, ids)


@st.composite
def outputs(draw):
    m = draw(st.integers(0, 4))
    ids = np.arange(1, m + 1, dtype=np.int64) * draw(st.integers(1, 1000))

    class Out:
        stamp_ns = draw(st.integers(0, 2**62))
        keypoints = draw(arrays(np.float64, (m, NUM_KEYPOINTS, 3), elements=ANY))
        confidence = draw(arrays(np.float64, (m, NUM_KEYPOINTS), elements=ANY))
        num_views = draw(arrays(np.int64, (m, NUM_KEYPOINTS), elements=st.integers(-5, 1000)))
        reproj_error = draw(arrays(np.float64, (m,), elements=ANY))
        state = draw(arrays(np.uint8, (m,), elements=st.integers(0, 2)))

    Out.ids = ids
    return Out


@FAST
@given(out=outputs())
def test_fusion_messages_from_any_output(out) -> None:
    poses = poses_to_msg(out, "world", ["cam0", "cam1"])
    assert [a.id for a in poses.animals] == out.ids.tolist()
    for animal in poses.animals:
        assert all(0.0 <= c <= 1.0 for c in animal.confidence)
        assert len(animal.keypoints) == NUM_KEYPOINTS
    markers = markers_to_msg(out, "world")
    for marker in markers.markers:
        assert all(math.isfinite(v) for p in marker.points for v in (p.x, p.y, p.z))


@FAST
@given(
    table=st.dictionaries(
        st.integers(0, 2**40),
        st.fixed_dictionaries(
            {
                "tracks": st.dictionaries(st.sampled_from(["cam0", "cam1", "cam7"]), st.integers()),
                "costs": st.dictionaries(st.sampled_from(["cam0", "cam1"]), ANY),
                "confidence": ANY,
            }
        ),
        max_size=5,
    ),
    stamp=st.integers(0, 2**62),
)
def test_identity_table_from_any_table(table, stamp) -> None:
    table = {
        k: {**v, "tracks": {c: t % 2**62 for c, t in v["tracks"].items()}} for k, v in table.items()
    }
    msg = identity_table_to_msg(table, stamp, "world", ["cam0", "cam1"])
    assert [b.global_id for b in msg.identities] == sorted(table)
    for binding in msg.identities:
        assert (len(binding.track_ids) == 2 and 0.0 <= binding.confidence <= 1.0) or math.isnan(
            binding.confidence
        )
