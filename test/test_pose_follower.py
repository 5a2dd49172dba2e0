"""pose_follower in rclpy: poses, predictions, identity events by code, output through tf."""

from __future__ import annotations

import time

import numpy as np
import pytest
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, PoseStamped, TransformStamped
from tf2_msgs.msg import TFMessage

from muppet3d_ros.core.follow import Candidate, FollowConfig, Follower
from muppet3d_ros.core.keypoints import PIGEON
from muppet3d_ros.core.transforms import TransformBuffer
from muppet3d_ros.messages import ns_to_stamp
from muppet3d_ros.msg import (
    AnimalPose3D,
    AnimalPose3DArray,
    IdentityEvent,
    IdentityTable,
    PredictedPose3DArray,
)
from muppet3d_ros.nodes.pose_follower import PoseFollower
from muppet3d_ros.nodes.qos import latched_qos

K = PIGEON.num_keypoints


def animal(ident: int, head_x: float, state: int = 1, views: int = 3) -> AnimalPose3D:
    a = AnimalPose3D(id=ident, state=state)
    a.keypoints = [Point(x=head_x, y=0.0, z=0.1) for _ in range(K)]
    a.valid = [True] * K
    a.confidence = [0.9] * K
    a.num_views = [views] * K
    a.has_head = True
    a.head.position.x, a.head.position.z = head_x, 0.1
    a.head.orientation.w = 1.0
    return a


def poses(stamp_ns: int, *animals: AnimalPose3D) -> AnimalPose3DArray:
    msg = AnimalPose3DArray(keypoint_names=list(PIGEON.keypoints), animals=list(animals))
    msg.header.stamp, msg.header.frame_id = ns_to_stamp(stamp_ns, Time), "world"
    return msg


def predicted(stamp_ns: int, source_ns: int, *animals: AnimalPose3D) -> PredictedPose3DArray:
    msg = PredictedPose3DArray(keypoint_names=list(PIGEON.keypoints), animals=list(animals))
    msg.header.stamp, msg.header.frame_id = ns_to_stamp(stamp_ns, Time), "world"
    msg.source_stamp = ns_to_stamp(source_ns, Time)
    return msg


def table(code: int, *ids: int) -> IdentityTable:
    return IdentityTable(events=[f"event {code}"], event_codes=[IdentityEvent(code=code, ids=ids)])


@pytest.fixture()
def follower(in_process):
    node, probe, spin = in_process(
        lambda: PoseFollower(), "-p", "display_frame:=screen", "-p", "follow_id:=3"
    )
    got: list[PoseStamped] = []
    probe.create_subscription(PoseStamped, "/pose_follower/head_pose", got.append, 10)
    pubs = {
        "poses": probe.create_publisher(AnimalPose3DArray, "/muppet3d/poses", 10),
        "predicted": probe.create_publisher(PredictedPose3DArray, "/muppet3d/predicted", 10),
        "table": probe.create_publisher(IdentityTable, "/muppet3d/identities", latched_qos()),
        "tf": probe.create_publisher(TFMessage, "/tf_static", latched_qos(depth=100)),
    }
    # The screen stands at x = 1 m, turned 90 degrees about z.
    tf = TransformStamped(child_frame_id="screen")
    tf.header.frame_id = "world"
    tf.transform.translation.x = 1.0
    tf.transform.rotation.z = tf.transform.rotation.w = np.sqrt(0.5)
    pubs["tf"].publish(TFMessage(transforms=[tf]))
    assert spin(lambda: all(p.get_subscription_count() for p in pubs.values()))
    assert spin(lambda: node.tf.lookup("screen", "world") is not None)

    def send(topic: str, msg, expect: bool = True) -> PoseStamped | None:
        before = len(got)
        pubs[topic].publish(msg)
        if expect:
            assert spin(lambda: len(got) > before, 5.0), f"no head pose after {topic}"
            return got[-1]
        spin(lambda: len(got) > before, 0.5)
        assert len(got) == before, f"a head pose after {topic} where none was due"
        return None

    return node, send, spin


def xyz(out: PoseStamped) -> list[float]:
    p = out.pose.position
    return [round(v, 6) for v in (p.x, p.y, p.z)]


def test_follows_predicted_then_pose_and_handles_events(follower) -> None:
    node, send, spin = follower
    t0 = time.time_ns()
    out = send("poses", poses(t0, animal(3, 0.5), animal(4, 0.9)))
    # world (0.5, 0, 0.1) seen from the screen: R^T (p - t).
    assert out.header.frame_id == "screen" and xyz(out) == [0.0, 0.5, 0.1]
    assert (out.header.stamp.sec, out.header.stamp.nanosec) == divmod(t0, 10**9)
    out = send("predicted", predicted(t0 + 50_000_000, t0, animal(3, 0.6), animal(4, 0.9)))
    assert xyz(out) == [0.0, 0.4, 0.1] and out.header.stamp.nanosec == (t0 + 50_000_000) % 10**9
    # A fresh prediction draws the stimulus: the pose of the same frame set is skipped.
    send("poses", poses(t0, animal(3, 0.5)), expect=False)
    time.sleep(0.15)  # the predicted stream stops: the newest pose again
    out = send("poses", poses(t0 + 100_000_000, animal(3, 0.55)))
    assert xyz(out) == [0.0, 0.45, 0.1]
    # A prediction with nothing usable (a far-off "now"): the skipped pose, once.
    s1 = t0 + 110_000_000
    send("predicted", predicted(s1 + 50_000_000, s1, animal(3, 0.6)))
    send("poses", poses(s1, animal(3, 0.52)), expect=False)
    empty = animal(3, 0.6)
    empty.has_head = False
    assert xyz(send("predicted", predicted(s1 + 60_000_000, s1, empty))) == [0.0, 0.48, 0.1]
    send("predicted", predicted(s1 + 70_000_000, s1, empty), expect=False)
    time.sleep(0.15)
    # Not enough views, or tentative: not followed.
    send("poses", poses(t0 + 133_000_000, animal(3, 0.5, views=1)), expect=False)
    send("poses", poses(t0 + 166_000_000, animal(3, 0.5, state=0)), expect=False)
    # Retired: waits; restored: follows again.
    send("table", table(IdentityEvent.RETIRED, 3), expect=False)
    assert spin(lambda: node.follower.waiting)
    send("poses", poses(t0 + 200_000_000, animal(3, 0.5)), expect=False)
    send("table", table(IdentityEvent.RESTORED, 3), expect=False)
    assert spin(lambda: not node.follower.waiting)
    assert xyz(send("poses", poses(t0 + 233_000_000, animal(3, 0.5)))) == [0.0, 0.5, 0.1]
    # Ambiguous: not followed until restored again.
    send("table", table(IdentityEvent.AMBIGUOUS, 3, 4), expect=False)
    send("poses", poses(t0 + 266_000_000, animal(3, 0.5)), expect=False)
    send("table", table(IdentityEvent.RESTORED, 3), expect=False)
    send("poses", poses(t0 + 300_000_000, animal(3, 0.5)))
    # A reset: what was followed is dropped, and said.
    send("table", table(IdentityEvent.RESET), expect=False)
    assert spin(lambda: node.diagnostics.counters[f"events/{IdentityEvent.RESET}"] == 1)


def test_any_id_moves_on_after_a_reset_or_an_ambiguity() -> None:
    f = Follower(FollowConfig(follow_id=-1))

    def seen(*ids: int) -> list[Candidate]:
        return [Candidate(i, 1, True, 3, 0.9, 0.0) for i in ids]

    assert f.choose(seen(5, 2)).id == 2
    assert f.choose(seen(5)).id == 5  # 2 gone: the lowest confirmed one left
    assert "stopped following id 5" in f.on_event(IdentityEvent.RESET, [])
    assert f.current is None and f.choose(seen(7, 9)).id == 7
    assert "ambiguous" in f.on_event(IdentityEvent.AMBIGUOUS, [7, 9])
    assert f.choose(seen(7, 9, 11)).id == 11
    # A coasting animal drives the stimulus only while its age is short.
    assert f.usable(Candidate(11, 2, True, 0, 0.9, 0.2))
    assert not f.usable(Candidate(11, 2, True, 0, 0.9, 0.8))
    assert not f.usable(Candidate(11, 1, True, 3, 0.1, 0.0))  # unsure head keypoints
    with pytest.raises(ValueError, match="follow_id"):
        FollowConfig(follow_id=-2)


def test_transform_buffer_composes_a_chain() -> None:
    buf = TransformBuffer()
    buf.set("world", "room", [1.0, 0.0, 0.0], [0.0, 0.0, np.sqrt(0.5), np.sqrt(0.5)])
    buf.set("room", "screen", [0.0, 2.0, 0.0], [0.0, 0.0, 0.0, 1.0])
    tf = buf.lookup("screen", "world")
    # screen's origin sits at world (1, 0, 0) + Rz90 (0, 2, 0) = (-1, 0, 0).
    assert np.allclose(tf.apply([-1.0, 0.0, 0.0]), 0.0)
    assert np.allclose((buf.lookup("world", "screen") @ tf).apply([0.3, 0.2, 0.1]), [0.3, 0.2, 0.1])
    assert buf.lookup("screen", "elsewhere") is None
    with pytest.raises(ValueError, match="quaternion"):
        buf.set("world", "bad", [0, 0, 0], [0, 0, 0, 0])
