"""The fusion node's own backlog is not a camera arriving late.

A message that reached the process within the deadline is fused even when the
node could not run until long after it: the executor runs due timers before
queued messages, and a deadline judged on the wall clock then would give up on
a camera whose message is already there, unread.
"""

from __future__ import annotations

import time

from test_fusion_node import CALIBRATION, CAMS, FRAME_NS, T0_NS, tracks_message

from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.messages import stamp_to_ns
from muppet3d_ros.msg import AnimalPose3DArray, Detection2DArray
from muppet3d_ros.nodes.fusion_node import FusionNode

DEADLINE_S = 0.1


def test_a_view_that_arrived_in_time_is_fused_after_the_node_stalled(in_process):
    rig = load_calibration(CALIBRATION)
    fusion, probe, spin = in_process(
        FusionNode,
        "--params-file",
        "config/fusion.yaml",
        "-p",
        f"calibration:={CALIBRATION}",
        "-p",
        f"sync.deadline_s:={DEADLINE_S}",
    )
    pubs = {c: probe.create_publisher(Detection2DArray, f"/{c}/tracks", 50) for c in CAMS}
    poses: list[AnimalPose3DArray] = []
    probe.create_subscription(AnimalPose3DArray, "/muppet3d/poses", poses.append, 50)
    assert spin(lambda: all(p.get_subscription_count() for p in pubs.values()))
    assert spin(lambda: fusion.poses_pub.get_subscription_count() > 0)

    def stamp(k: int) -> int:
        return T0_NS + k * FRAME_NS

    # Steady frames first: the synchroniser learns the period and the phases.
    for k in range(15):
        for cam in CAMS:
            pubs[cam].publish(tracks_message(rig, cam, k, stamp(k)))
        spin(lambda: False, timeout=FRAME_NS * 1e-9)
    assert spin(lambda: any(stamp_to_ns(p.header.stamp) == stamp(14) for p in poses))
    late_before = fusion.sync.counters["dropped_late"]

    # Frame 15: three views are read; the fourth arrives at once, but the node
    # cannot run (here: is not spun) until well past the deadline.
    received = fusion.sync.counters["received"]
    for cam in CAMS[:3]:
        pubs[cam].publish(tracks_message(rig, cam, 15, stamp(15)))
    assert spin(lambda: fusion.sync.counters["received"] == received + 3)
    pubs["cam3"].publish(tracks_message(rig, "cam3", 15, stamp(15)))
    time.sleep(4 * DEADLINE_S)

    def fused_15() -> AnimalPose3DArray | None:
        return next((p for p in poses if stamp_to_ns(p.header.stamp) == stamp(15)), None)

    assert spin(lambda: fused_15() is not None, timeout=5.0)
    assert sorted(fused_15().cameras) == CAMS
    assert fusion.sync.counters["dropped_late"] == late_before
