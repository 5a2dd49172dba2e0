"""Conversion of fusion outputs to AnimalPose3DArray, IdentityTable and MarkerArray."""

from __future__ import annotations

import math

import numpy as np
from visualization_msgs.msg import Marker

from muppet3d_ros.core.fusion import FusionOutput
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES, SKELETON, TAIL
from muppet3d_ros.msg import AnimalPose3D
from muppet3d_ros.nodes.fusion_msgs import (
    identity_color,
    identity_table_to_msg,
    markers_to_msg,
    poses_to_msg,
)

STAMP = 12 * 1_000_000_000 + 345


def output() -> FusionOutput:
    kp = np.arange(2 * 9 * 3, dtype=np.float64).reshape(2, 9, 3) * 0.01
    kp[1, TAIL] = np.nan
    conf = np.full((2, 9), 0.9)
    conf[1, TAIL] = 0.0
    views = np.full((2, 9), 3)
    views[1, TAIL] = 0
    table = {
        3: {
            "tracks": {"cam0": 17, "cam2": 4},
            "costs": {"cam0": 1.5, "cam2": 2.5},
            "confidence": 0.8,
        },
        7: {"tracks": {"cam1": 2}, "costs": {"cam1": 0.5}, "confidence": 1.0},
    }
    return FusionOutput(
        stamp_ns=STAMP,
        ids=np.array([3, 7]),
        keypoints=kp,
        confidence=conf,
        num_views=views,
        reproj_error=np.array([1.25, np.nan]),
        state=np.array([1, 2], dtype=np.uint8),
        table=table,
        table_changed=True,
        events=["bound cam2:4 to id 3"],
    )


def test_poses_mask_what_is_missing_and_keep_names_states_and_stamp():
    msg = poses_to_msg(output(), "world", ["cam0", "cam1", "cam2"])
    assert msg.header.stamp.sec == 12 and msg.header.stamp.nanosec == 345
    assert msg.header.frame_id == "world"
    assert list(msg.keypoint_names) == list(KEYPOINT_NAMES) and msg.cameras == [
        "cam0",
        "cam1",
        "cam2",
    ]
    a, b = msg.animals
    assert (a.id, a.state, b.id, b.state) == (
        3,
        AnimalPose3D.STATE_CONFIRMED,
        7,
        AnimalPose3D.STATE_COASTING,
    )
    assert math.isclose(a.keypoints[1].y, 0.04) and math.isclose(a.reprojection_error, 1.25)
    assert not b.valid[TAIL] and b.valid[0] and all(a.valid)
    assert (b.keypoints[TAIL].x, b.keypoints[TAIL].z) == (0.0, 0.0)
    assert b.confidence[TAIL] == 0.0 and b.num_views[TAIL] == 0 and b.num_views[0] == 3
    assert a.has_reprojection_error and not b.has_reprojection_error
    assert b.reprojection_error == 0.0
    # No filters in this output: no motion to report, masked as missing.
    assert all(v.x == 0.0 for v in a.velocities) and all(s == 0.0 for s in a.position_std)


def test_identity_table_parallel_to_camera_names():
    out = output()
    msg = identity_table_to_msg(
        out.table, STAMP, "world", ["cam0", "cam1", "cam2", "cam3"], out.events
    )
    assert msg.camera_names == ["cam0", "cam1", "cam2", "cam3"] and msg.events == out.events
    first, second = msg.identities
    assert first.global_id == 3 and list(first.track_ids) == [17, -1, 4, -1]
    assert first.costs[0] == 1.5 and list(first.cost_valid) == [True, False, True, False]
    assert first.costs[1] == 0.0 and [e.code for e in msg.event_codes] == [0]
    assert math.isclose(first.confidence, 0.8, rel_tol=1e-6)
    assert list(second.track_ids) == [-1, 2, -1, -1]


def test_markers_deleteall_spheres_lines_labels():
    msg = markers_to_msg(output(), "world", lifetime_s=0.5)
    first = msg.markers[0]
    assert first.action == Marker.DELETEALL
    by = {(m.ns, m.id): m for m in msg.markers[1:]}
    assert set(by) == {(n, i) for n in ("keypoints", "skeleton", "label") for i in (3, 7)}
    assert len(by[("keypoints", 3)].points) == 9 and len(by[("keypoints", 7)].points) == 8
    # skeleton edges touching the missing tail are left out
    with_tail = sum(TAIL in e for e in SKELETON)
    assert len(by[("skeleton", 3)].points) == 2 * len(SKELETON)
    assert len(by[("skeleton", 7)].points) == 2 * (len(SKELETON) - with_tail)
    assert by[("label", 7)].text == "7" and by[("keypoints", 7)].color.a < 1.0
    assert by[("keypoints", 3)].lifetime.nanosec == 500_000_000
    assert all(m.header.frame_id == "world" for m in msg.markers)
    assert identity_color(3) == by[("skeleton", 3)].color and identity_color(3) != identity_color(4)
