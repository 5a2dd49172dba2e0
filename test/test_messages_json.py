"""Every output message survives a rosbridge-style JSON round trip, NaN-producing cases too.

rosbridge and Foxglove turn a message into a dict (as ``message_to_ordereddict``)
and then into strict JSON: a NaN anywhere fails, a ``uint8[]`` becomes base64.
The messages are built from a real fusion of a simulated flock, with a missing
keypoint, coasting animals (no reprojection error) and unbound cameras.
"""

from __future__ import annotations

import array
import base64
import json
from dataclasses import dataclass, replace

import numpy as np
import pytest

from muppet3d_ros.core.identity_events import IdentityEventKind, reset_event
from muppet3d_ros.core.keypoints import PIGEON, TAIL
from muppet3d_ros.core.predict import predict_to
from muppet3d_ros.messages import animal_poses_from_msgs
from muppet3d_ros.msg import IdentityEvent
from muppet3d_ros.nodes.fusion_msgs import (
    identity_table_to_msg,
    markers_to_msg,
    poses_to_msg,
    predicted_to_msg,
)
from muppet3d_ros.offline.pipeline import SIMULATOR_WORLD, Pipeline, PipelineConfig
from muppet3d_ros.sim.noise import noisy_sequence
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate


def _as_rosbridge_dict(value):
    """A message as rosbridge's JSON encoder sees it (rosidl_runtime_py's message_to_ordereddict
    is not installable here): fields by their type, uint8[] as base64 as rosbridge sends it."""
    if hasattr(value, "get_fields_and_field_types"):
        out = {}
        for name, kind in value.get_fields_and_field_types().items():
            field = getattr(value, name)
            if kind in ("sequence<uint8>", "sequence<octet>"):
                out[name] = base64.b64encode(bytes(field)).decode()
            else:
                out[name] = _as_rosbridge_dict(field)
        return out
    if isinstance(value, (list, tuple, array.array, np.ndarray)):
        return [_as_rosbridge_dict(v) for v in value]
    if isinstance(value, np.generic):
        return value.item()
    return value


def _strict_json(msg) -> dict:
    text = json.dumps(_as_rosbridge_dict(msg), allow_nan=False)
    return json.loads(text)


@dataclass
class _FrameSet:
    stamp_ns: int
    views: dict


@pytest.fixture(scope="module")
def fused():
    """Fusion of 3 birds over 1 s, then a frame set one camera alone sees without tails."""
    seq = generate(Scenario(n_animals=3, duration_s=1.0, seed=1))
    pipeline = Pipeline(seq.rig, seq.rig.names, PipelineConfig(algorithm=SIMULATOR_WORLD))
    outs = [o for views in noisy_sequence(seq) for det in views for o in pipeline.push(det)]
    outs += pipeline.finish()
    last = replace(pipeline.result.tracks["cam0"][-1], stamp_ns=outs[-1].stamp_ns + 33_333_333)
    last.keypoints = last.keypoints.copy()
    last.keypoints[:, TAIL, 2] = 0.0
    outs.append(pipeline.fusion.step(_FrameSet(last.stamp_ns, {"cam0": last})))
    return outs


def test_poses_predicted_table_and_markers_are_strict_json(fused) -> None:
    out = fused[-1]
    assert len(out.ids) and (out.state == 2).all(), "the last frame set should coast"
    assert np.isnan(out.reproj_error).all()
    lost = out.keypoints.copy()
    lost[0, TAIL] = np.nan  # a keypoint the filter has no estimate of
    poses = _strict_json(poses_to_msg(replace(out, keypoints=lost), "world", ["cam0"], PIGEON))
    assert poses["animals"][0]["valid"][TAIL] is False
    animal = poses["animals"][0]
    # Counts are integers, not base64 strings; a missing value is masked, not NaN.
    assert isinstance(animal["num_views"], list) and all(
        isinstance(n, int) for n in animal["num_views"]
    )
    assert animal["has_reprojection_error"] is False and animal["reprojection_error"] == 0.0
    assert len(animal["valid"]) == PIGEON.num_keypoints
    at = predict_to(out.motion, out.stamp_ns + 50_000_000)
    ahead = predicted_to_msg(out, at, 0.05, "world", PIGEON)
    predicted = _strict_json(ahead)
    assert predicted["horizon_s"] == pytest.approx(0.05)
    assert all(a["age_s"] >= 0.05 for a in predicted["animals"])
    table = dict(out.table)
    table[99] = {"tracks": {"cam0": 4}, "costs": {}, "confidence": float("nan")}
    events = [*out.events, reset_event("stamps jumped back"), "free text"]
    msg = identity_table_to_msg(table, out.stamp_ns, "world", ["cam0", "cam1"], events)
    js = _strict_json(msg)
    unbound = next(b for b in js["identities"] if b["global_id"] == 99)
    assert unbound["cost_valid"] == [False, False] and unbound["costs"] == [0.0, 0.0]
    codes = [e["code"] for e in js["event_codes"]]
    assert codes[-2:] == [IdentityEvent.RESET, IdentityEvent.OTHER]
    assert IdentityEvent.RESET == IdentityEventKind.RESET
    _strict_json(markers_to_msg(out, "world", skeleton=PIGEON))


def test_a_fused_pose_has_velocity_std_and_head_and_reads_back(fused) -> None:
    out = fused[-2]  # every camera: triangulated
    msg = poses_to_msg(out, "world", ["cam0", "cam1"], PIGEON)
    _strict_json(msg)
    back = animal_poses_from_msgs(msg.animals, PIGEON.num_keypoints)
    assert np.array_equal(np.isnan(back.keypoints), np.isnan(out.keypoints))
    seen = np.isfinite(out.keypoints).all(axis=2)
    assert np.allclose(back.keypoints[seen], out.keypoints[seen])
    assert np.allclose(back.velocity[seen], out.motion.v[seen])
    assert np.allclose(back.position_std[seen], np.sqrt(out.motion.P00[seen]), rtol=1e-6)
    assert (back.position_std[seen] > 0).all() and (back.age_s == 0).all()
    head = [a for a in msg.animals if a.has_head]
    assert head, "the birds' heads were seen"
    q = head[0].head.orientation
    assert np.isclose(np.linalg.norm([q.x, q.y, q.z, q.w]), 1.0)
