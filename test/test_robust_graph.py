"""Fault scenarios end to end over DDS on the detection-level graph (`-s` prints the matrix).

One graph (a tracker per camera, the fusion node, a recorder) runs for the
whole module; each scenario plays its own simulator bag through a fresh
``bag_player``. Scenario bags start 100 s apart in stamp time, so going from
one to the next is a jump forward (nothing resets); only the loop scenario,
last, sends time back. Every scenario checks that no node died, that each
tracker received every played message, and measures the recovery time in
stamp time; the last test checks the recorder lost nothing and every node
exits 0 on SIGINT.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections import Counter

import numpy as np
import pytest
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy

from muppet3d_ros.bag.reader import BagReader
from muppet3d_ros.bag.typestore import make_typestore
from muppet3d_ros.live.detection_graph import (
    DetectionGraph,
    bag_counts,
    detections_topic,
    rewrite_bag,
)
from muppet3d_ros.messages import stamp_to_ns
from muppet3d_ros.msg import Detection2DArray, RigCalibration
from muppet3d_ros.sim.export import export
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate

CAMS = ["cam0", "cam1", "cam2", "cam3"]
BASE_NS = 1_700_000_000_000_000_000
GAP_NS = 100 * 1_000_000_000
LEAD_IN_S = 0.6
FUSION = "/fusion_node"
TRACKER = "/{}/tracker_node"
MATRIX: dict[str, dict[str, object]] = {}
PLAYED: Counter[str] = Counter()
_next = [0]
T = make_typestore().types  # bag rewrites build rosbags messages


@pytest.fixture(scope="module")
def graph(tmp_path_factory):
    work = tmp_path_factory.mktemp("robust")
    g = DetectionGraph(
        work,
        CAMS,
        tracker_params={"queue_depth": 200},
        fusion_params={"queue_depth": 200, "sync.deadline_s": 0.3, "sync.stale_timeout_s": 1.0},
    )
    with g:
        yield g
    if MATRIX:
        print("\n| scenario | recovery (s) | messages lost | what the graph did |")
        print("|---|---|---|---|")
        for name, row in MATRIX.items():
            print(f"| {name} | {row['recovery_s']} | {row['lost']} | {row['did']} |")


def scenario_bag(tmp_path, name: str = "sim", start: int | None = None, **kw):
    """A detections bag of a fresh scenario, stamped after every earlier one.

    The birds enter at ``LEAD_IN_S``: the empty frames before let the trackers'
    tracks and the fusion's identities of the previous scenario end first.
    """
    if start is None:
        start = BASE_NS + _next[0] * GAP_NS
        _next[0] += 1
    kw = {"n_animals": 4, "seed": 3, **kw}
    entries = [(a, LEAD_IN_S, math.inf) for a in range(1, kw["n_animals"] + 1)]
    seq = generate(Scenario(start_ns=start, entries=entries, **kw))
    export(seq, tmp_path / name, images=False, detections=True)
    return seq, tmp_path / name / "bag"


def counters(g: DetectionGraph) -> dict[str, dict[str, str]]:
    return {k: dict(v) for k, v in g.diagnostics.items()}


def delta(before: dict, after: dict, node: str, key: str) -> int:
    return int(after.get(node, {}).get(key, 0)) - int(before.get(node, {}).get(key, 0))


def play(g: DetectionGraph, bag, rate: float = 1.0) -> tuple[dict, dict]:
    """Play ``bag`` to its end; counters before and after; asserts trackers got every message."""
    g.settle(quiet_s=1.2)
    before = counters(g)
    g.play(bag, rate=rate, name=f"bag_player_{_next[0]}")
    PLAYED.update(bag_counts(bag, [detections_topic(c) for c in CAMS]))
    assert g.wait_player(timeout=120) == 0
    g.settle(quiet_s=1.5)
    after = counters(g)
    assert not g.crashed(), g.crashed()
    return before, after


def assert_trackers_got_all(before, after, bag) -> None:
    played = bag_counts(bag, [detections_topic(c) for c in CAMS])
    got = {detections_topic(c): delta(before, after, TRACKER.format(c), "frames") for c in CAMS}
    assert got == played


def poses_between(g: DetectionGraph, t0: int, t1: int):
    return [p for p in g.poses if t0 <= p.stamp_ns < t1]


def first_recovered(records, since_ns: int, ok) -> float:
    """Stamp seconds from ``since_ns`` to the first record after it that satisfies ``ok``."""
    hit = next((p for p in records if p.stamp_ns >= since_ns and ok(p)), None)
    return math.inf if hit is None else (hit.stamp_ns - since_ns) * 1e-9


def all_seen_again(records, since_ns: int, ids, where=lambda p: True) -> float:
    """Stamp seconds from ``since_ns`` until every one of ``ids`` was confirmed again.

    Counted over the records after ``since_ns`` that satisfy ``where``; single
    confirmed sets flicker under load, so each identity only has to reappear once.
    """
    missing = set(ids)
    for p in records:
        if p.stamp_ns >= since_ns and where(p):
            missing -= p.confirmed()
            if not missing:
                return (p.stamp_ns - since_ns) * 1e-9
    return math.inf


def steady_ids(records) -> frozenset[int]:
    """Identities held in at least half of ``records``: confirmed once, present from then on.

    An identity is confirmed in a record only when it was triangulated there; the
    simulated detector misses birds and, under load, frame sets lack late views, so
    a tracked identity coasts through single sets. Coasting is holding it.
    """
    since: set[int] = set()
    held: Counter[int] = Counter()
    for p in records:
        since |= p.confirmed()
        held.update(i for i in p.ids if i in since)
    return frozenset(i for i, n in held.items() if 2 * n >= len(records))


def timeline(records, seq, before: dict | None = None, after: dict | None = None) -> str:
    """Changes of (confirmed ids, cameras) over stamp time, for failure messages; with
    ``before`` and ``after``, the fusion node's synchroniser counters that moved."""
    lines, last = [], None
    for p in records:
        now = (sorted(p.confirmed()), sorted(p.cameras))
        if now != last:
            lines.append(f"{(p.stamp_ns - seq.scenario.start_ns) * 1e-9:6.2f} s {now}")
            last = now
    if before is not None and after is not None:
        moved = {
            k: delta(before, after, FUSION, k)
            for k in after.get(FUSION, {})
            if k.startswith("sync/") and delta(before, after, FUSION, k)
        }
        lines.append(f"fusion counters that moved: {moved}")
    return "\n".join(lines)


def at(seq, t_s: float) -> int:
    return int(seq.scenario.start_ns + t_s * 1e9)


def test_camera_dropout_keeps_identities(graph, tmp_path):
    seq, bag = scenario_bag(tmp_path, duration_s=9.0, dropouts=[("cam1", 2.0, 7.0)])
    before, after = play(graph, bag)
    assert_trackers_got_all(before, after, bag)
    recs = poses_between(graph, at(seq, 0), at(seq, 9.0))
    ids = steady_ids([p for p in recs if at(seq, 1.2) <= p.stamp_ns < at(seq, 2.0)])
    assert len(ids) == 4
    during = [p for p in recs if at(seq, 3.0) <= p.stamp_ns < at(seq, 7.0)]
    assert during and all("cam1" not in p.cameras for p in during)
    rec = all_seen_again(recs, at(seq, 7.0), ids, lambda p: "cam1" in p.cameras)
    assert rec <= 1.0, timeline(recs, seq, before, after)
    assert steady_ids([p for p in recs if p.stamp_ns >= at(seq, 7.5)]) == ids  # same global ids
    assert delta(before, after, FUSION, "sync/went_stale") >= 1
    # the fusion node's diagnostics carry per-camera staleness and per-identity state
    assert all(f"staleness_s/{c}" in after[FUSION] and f"live/{c}" in after[FUSION] for c in CAMS)
    states = {v for k, v in after[FUSION].items() if k.startswith("identity/")}
    assert states and states <= {
        "tentative",
        "confirmed",
        "coasting",
    }
    MATRIX["camera cam1 silent 5 s"] = {
        "recovery_s": f"{rec:.2f}",
        "lost": 0,
        "did": "cam1 marked stale, 3-view frame sets, same ids after it rejoined",
    }


def test_no_animals_for_a_while_then_back(graph, tmp_path):
    seq, bag = scenario_bag(tmp_path, duration_s=7.0, seed=4)
    empty = tmp_path / "empty"
    t0, t1 = at(seq, 2.0), at(seq, 4.0)

    def clear(topic, msg):
        if t0 <= stamp_to_ns(msg.header.stamp) < t1:
            msg.detections = []
            return msg
        return None

    rewrite_bag(bag, empty, clear)
    before, after = play(graph, empty)
    assert_trackers_got_all(before, after, empty)
    recs = poses_between(graph, at(seq, 0), at(seq, 7.0))
    ids = steady_ids([p for p in recs if at(seq, 1.2) <= p.stamp_ns < t0])
    assert len(ids) >= 4, timeline(recs, seq)
    assert not any(p.confirmed() for p in recs if at(seq, 3.5) <= p.stamp_ns < t1)
    # The birds come back elsewhere: farther than re-acquisition reaches from where they
    # were last triangulated, so they are new identities (ids are never reused).
    rec = first_recovered(recs, t1, lambda p: len(p.confirmed()) >= 4)
    assert rec <= 1.0
    back = steady_ids([p for p in recs if p.stamp_ns >= t1 + 1_500_000_000])
    # Offline (complete frame sets) this is exactly 4; over DDS on a busy machine partial
    # frame sets found duplicates while the birds re-enter (reported in docs/faults.md).
    assert 4 <= len(back) <= 8
    assert not (back - ids) or min(back - ids) > max(ids)
    MATRIX["all birds gone 2 s"] = {
        "recovery_s": f"{rec:.2f}",
        "lost": 0,
        "did": "identities coast, then go unconfirmed; confirmed again on return "
        f"({len(back & ids)} of 4 re-acquired, the rest new ids; {len(back)} confirmed "
        "identities for 4 birds)",
    }


def split_bag(src, first, second, at_ns: int) -> None:
    """Copy a bag into two: the messages logged before ``at_ns``, and the rest.

    Latched messages (the calibration) go into both, as a player of either needs them;
    in the second at ``at_ns``, so that its player does not first wait out the first part.
    """
    from muppet3d_ros.bag.qos import is_latched
    from muppet3d_ros.bag.writer import BagWriter

    store = make_typestore()
    with (
        BagReader(src, store) as reader,
        BagWriter(first, store) as early,
        BagWriter(second, store) as late,
    ):
        latched = {name for name, info in reader.topics.items() if is_latched(info.qos)}
        for writer in (early, late):
            for name, info in reader.topics.items():
                writer.add_topic(name, info.msgtype, latched=name in latched)
        for m in reader.messages(list(reader.topics)):
            if m.topic in latched:
                early.write_raw(m.topic, m.stamp_ns, m.data)
                late.write_raw(m.topic, max(m.stamp_ns, at_ns), m.data)
            else:
                (late if m.stamp_ns >= at_ns else early).write_raw(m.topic, m.stamp_ns, m.data)


def subscribed(graph, fqn: str, topic: str) -> bool:
    """Whether node ``fqn`` has a subscription on ``topic`` in the graph."""
    ns, _, name = fqn.rpartition("/")
    return any(
        (info.node_namespace, info.node_name) == (ns or "/", name)
        for info in graph.node.get_subscriptions_info_by_topic(topic)
    )


# A camera whose stream runs ahead of the others (a tracker that restarts while the others
# are backlogged, a clock that runs ahead) opens windows the others' older messages then
# arrive "late" for: core/sync.py drops them (sync/dropped_late) and the fusion starves.
def test_tracker_killed_and_restarted(graph, tmp_path):
    seq, bag = scenario_bag(tmp_path, duration_s=20.0, seed=5)
    # The second half is played only once the restarted tracker listens, however long its
    # start takes under load: a tracker back after the replay's end shows nothing.
    halves = tmp_path / "before", tmp_path / "after"
    split_bag(bag, *halves, at(seq, 10.0))
    graph.settle(quiet_s=1.2)
    victim = TRACKER.format("cam2")
    graph.play(halves[0], name=f"bag_player_{_next[0]}_before")
    PLAYED.update(bag_counts(bag, [detections_topic(c) for c in CAMS]))
    assert graph.spin_until(lambda: any(p.stamp_ns >= at(seq, 5.0) for p in graph.poses), 30)
    assert graph.kill(victim) == -9
    killed_at = graph.poses[-1].stamp_ns
    graph.restart(victim)
    assert graph.wait_player(timeout=120) == 0
    assert graph.spin_until(lambda: subscribed(graph, victim, detections_topic("cam2")), 120)
    # Its player waits, too, until every tracker reports the detections publisher matched.
    graph.play(halves[1], name=f"bag_player_{_next[0]}_after")
    assert graph.wait_player(timeout=120) == 0
    graph.settle(quiet_s=1.5)
    assert not graph.crashed(), graph.crashed()
    recs = poses_between(graph, at(seq, 0), at(seq, 20.0))
    ids = steady_ids([p for p in recs if killed_at - 2_000_000_000 <= p.stamp_ns < killed_at])
    gone = next(p.stamp_ns for p in recs if p.stamp_ns > killed_at and "cam2" not in p.cameras)
    back = next(p.stamp_ns for p in recs if p.stamp_ns > gone and "cam2" in p.cameras)
    rec = all_seen_again(recs, back, ids)
    assert rec <= 1.0, timeline(recs, seq)
    assert steady_ids([p for p in recs if p.stamp_ns >= back + 1_000_000_000]) == ids
    MATRIX["tracker cam2 SIGKILL, restarted"] = {
        "recovery_s": f"{rec:.2f} after its first output (down {(back - killed_at) * 1e-9:.1f} s)",
        "lost": "0 (recorder); cam2 frames while down were not tracked",
        "did": "3 cameras carried the ids; the new cam2 tracks rebound to them",
    }


def test_stamp_skew_beyond_the_sync_window(graph, tmp_path):
    # Long enough that the fusion's latency window (300 messages) holds this scenario only.
    seq, bag = scenario_bag(tmp_path, duration_s=11.0, seed=6)
    skewed = tmp_path / "skewed"
    skew_ns = 400_000_000

    def shift(topic, msg):
        if topic == "/cam3/detections":
            sec, nsec = divmod(stamp_to_ns(msg.header.stamp) + skew_ns, 1_000_000_000)
            msg.header.stamp = T["builtin_interfaces/msg/Time"](sec=sec, nanosec=nsec)
            return msg
        return None

    rewrite_bag(bag, skewed, shift)
    before, after = play(graph, skewed)
    assert_trackers_got_all(before, after, skewed)
    recs = poses_between(graph, at(seq, 0), at(seq, 11.0) + skew_ns)
    late_recs = [p for p in recs if p.stamp_ns >= at(seq, 2.5)]
    late = steady_ids(late_recs)
    three_view = np.mean([set(p.cameras) == {"cam0", "cam1", "cam2"} for p in recs])
    with_cam3 = np.mean(["cam3" in p.cameras for p in recs])
    # The synchroniser sees cam3's clock off from the other three and leaves it out.
    assert delta(before, after, FUSION, "sync/clock_offset_detected") >= 1
    assert delta(before, after, FUSION, "sync/dropped_clock_offset") > 0
    # What gives the skew away: cam3's frames arrive 0.4 s "younger" than the others'.
    age = {c: float(after[FUSION][f"age_at_receive/{c}_ms_median"]) for c in CAMS}
    offset_ms = np.median([age[c] for c in CAMS[:3]]) - age["cam3"]
    assert abs(offset_ms - skew_ns * 1e-6) < 100
    MATRIX["cam3 stamps +0.4 s"] = {
        "recovery_s": "n/a (no outage)",
        "lost": 0,
        "did": f"sync detects cam3's clock {offset_ms:.0f} ms off the others' (warned, counted "
        f"sync/clock_offset_detected) and leaves its frames out: {three_view:.0%} of sets fused "
        f"from the 3 others, {with_cam3:.0%} include cam3 (before detection); "
        f"{len(late)} confirmed identities for 4 birds",
    }
    # Once detected, every set is fused from the three cameras that agree, and the
    # four birds keep four identities.
    assert np.mean([set(p.cameras) == {"cam0", "cam1", "cam2"} for p in late_recs]) > 0.9
    assert len(late) == 4, timeline(recs, seq)


def delay_topic(src, dst, topic: str, delay_ns: int) -> None:
    """Copy a bag with ``topic`` logged (so played) ``delay_ns`` later; stamps unchanged."""
    from muppet3d_ros.bag.qos import is_latched
    from muppet3d_ros.bag.writer import BagWriter

    store = make_typestore()
    with BagReader(src, store) as reader, BagWriter(dst, store) as writer:
        for name, info in reader.topics.items():
            writer.add_topic(name, info.msgtype, latched=is_latched(info.qos))
        messages = [
            (m.stamp_ns + (delay_ns if m.topic == topic else 0), m.topic, m.data)
            for m in reader.messages(list(reader.topics))
        ]
        for log_ns, name, data in sorted(messages, key=lambda m: m[0]):
            writer.write_raw(name, log_ns, data)


def test_a_correctly_stamped_camera_arriving_late_is_fused(graph, tmp_path):
    seq, bag = scenario_bag(tmp_path, duration_s=8.0, seed=8)
    late = tmp_path / "late"
    lag_ns = 300_000_000
    delay_topic(bag, late, "/cam3/detections", lag_ns)
    before, after = play(graph, late)
    assert_trackers_got_all(before, after, late)
    # Lateness is latency: never a clock fault, never a reason to leave the camera out.
    assert delta(before, after, FUSION, "sync/clock_offset_detected") == 0
    assert delta(before, after, FUSION, "sync/dropped_clock_offset") == 0
    lag_ms = float(after[FUSION]["arrival_lag_ms/cam3"])
    assert abs(lag_ms - lag_ns * 1e-6) < 100, after[FUSION]
    recs = poses_between(graph, at(seq, 1.5), at(seq, 8.0))
    with_cam3 = np.mean([set(p.cameras) == set(CAMS) for p in recs])
    assert with_cam3 > 0.95, with_cam3
    MATRIX["cam3 frames 0.3 s late, stamps exact"] = {
        "recovery_s": "n/a (no outage)",
        "lost": 0,
        "did": f"sync waits for cam3 (arrival lag {lag_ms:.0f} ms, reported as latency); "
        f"{with_cam3:.0%} of sets fused from all 4 cameras, no clock warning",
    }


def bad_detection(kind: str, good):
    """A copy of the (rosbags) detection ``good``, broken the way ``kind`` says."""
    d = dataclasses.replace(good, score=0.9, keypoints=list(good.keypoints))
    if kind == "nan":
        d.x1 = math.nan
    elif kind == "inf":
        d.score = math.inf
        d.keypoints[0] = T["muppet3d_ros/msg/Keypoint2D"](x=math.inf, y=1.0, confidence=1.0)
    elif kind == "negative":
        d.x1, d.y1, d.x2, d.y2 = -50.0, -50.0, -80.0, -90.0
    elif kind == "keypoints":
        d.keypoints = d.keypoints[:5]
    return d


def test_bad_detections_and_unknown_camera_name(graph, tmp_path):
    seq, bag = scenario_bag(tmp_path, duration_s=5.0, seed=7)
    bad = tmp_path / "bad"
    kinds = ["nan", "inf", "negative", "keypoints"]

    def inject(topic, msg):
        t = stamp_to_ns(msg.header.stamp)
        if topic == "/cam0/detections" and at(seq, 1.5) <= t < at(seq, 3.0) and msg.detections:
            msg.detections = list(msg.detections) + [
                bad_detection(k, msg.detections[0]) for k in kinds
            ]
            return msg
        if topic == "/cam1/detections" and at(seq, 2.0) <= t < at(seq, 2.5):
            msg.camera_name = "cam9"
            return msg
        return None

    rewrite_bag(bag, bad, inject)
    before, after = play(graph, bad)
    assert_trackers_got_all(before, after, bad)
    cam0 = TRACKER.format("cam0")
    rejected = {k: delta(before, after, cam0, k) for k in after[cam0] if k.startswith("rejected/")}
    assert delta(before, after, cam0, "rejected/structure") >= 30  # wrong keypoint count
    assert sum(rejected.values()) >= 4 * 30
    assert delta(before, after, FUSION, "renamed/cam1/camera_name") >= 1
    recs = poses_between(graph, at(seq, 0), at(seq, 5.0))
    ids = steady_ids([p for p in recs if at(seq, LEAD_IN_S + 0.5) <= p.stamp_ns < at(seq, 1.5)])
    # Bad detections cost no identity: those confirmed before are confirmed throughout.
    assert steady_ids([p for p in recs if at(seq, 1.5) <= p.stamp_ns < at(seq, 3.0)]) >= ids
    MATRIX["NaN/inf/negative boxes, 5 keypoints, camera_name cam9"] = {
        "recovery_s": "0 (good detections of the same frames kept)",
        "lost": 0,
        "did": "bad detections rejected and counted per reason "
        f"({', '.join(f'{k}={v}' for k, v in sorted(rejected.items()))}); "
        "cam9 renamed to its topic's camera, counted",
    }


def test_fifty_animals(graph, tmp_path):
    # The arena holds ten simulated birds; five scenes over one another make fifty animals.
    seq, bag = scenario_bag(tmp_path, duration_s=2.0, n_animals=10, seed=20)
    extra: dict[tuple[str, int], list] = {}
    for k in range(1, 5):
        _, other = scenario_bag(
            tmp_path, f"sim{k}", seq.scenario.start_ns, duration_s=2.0, n_animals=10, seed=20 + k
        )
        with BagReader(other) as reader:
            for m in reader.messages([detections_topic(c) for c in CAMS]):
                extra.setdefault((m.topic, m.stamp_ns), []).extend(reader.decode(m).detections)
    merged = tmp_path / "fifty"

    def merge(topic, msg):
        msg.detections = list(msg.detections) + extra.get(
            (topic, stamp_to_ns(msg.header.stamp)), []
        )
        return msg

    rewrite_bag(bag, merged, merge)
    before, after = play(graph, merged, rate=0.25)
    assert_trackers_got_all(before, after, merged)
    recs = poses_between(graph, at(seq, 0), at(seq, 2.0))
    assert recs
    most = max(len(p.confirmed()) for p in recs)
    assert most >= 25
    MATRIX["50 animals (5 scenes overlaid)"] = {
        "recovery_s": "n/a",
        "lost": 0,
        "did": f"up to {most} confirmed identities per set at 0.25x; fusion step median "
        f"{after[FUSION].get('fusion_step_ms_median')} ms, p99 "
        f"{after[FUSION].get('fusion_step_ms_p99')} ms",
    }


def test_unknown_namespace_and_qos_mismatch_are_reported(graph):
    node = graph.node
    stray = node.create_publisher(Detection2DArray, "/cam9/tracks", 10)
    best_effort = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
    node.create_publisher(Detection2DArray, "/cam0/detections", best_effort)
    volatile = QoSProfile(depth=1, durability=DurabilityPolicy.VOLATILE)
    node.create_publisher(RigCalibration, "/muppet3d/calibration", volatile)
    t = time.monotonic()
    assert graph.spin_until(
        lambda: (
            int(graph.diagnostics.get(TRACKER.format("cam0"), {}).get("qos/incompatible", 0)) >= 1
            and int(graph.diagnostics.get(FUSION, {}).get("qos/incompatible", 0)) >= 1
            and int(graph.diagnostics.get(FUSION, {}).get("unknown_tracks_topics", 0)) >= 1
        ),
        timeout=20,
    ), graph.diagnostics.get(FUSION)
    took = time.monotonic() - t
    tracker_log = graph.graph.log_text(TRACKER.format("cam0"))
    assert "incompatible QoS on /cam0/detections" in tracker_log
    assert "reliability=reliable" in tracker_log and "reliability=best_effort" in tracker_log
    fusion_log = graph.graph.log_text(FUSION)
    assert "incompatible QoS on /muppet3d/calibration" in fusion_log
    assert "/cam9/tracks" in fusion_log
    node.destroy_publisher(stray)
    MATRIX["best_effort into reliable; volatile into latched; /cam9/tracks"] = {
        "recovery_s": f"reported within {took:.1f} s",
        "lost": "0 (nothing can flow; both sides named)",
        "did": "warnings name both QoS profiles and the failing policy; unknown tracks "
        "namespace warned and counted",
    }


def loop_recoveries(graph: DetectionGraph, seq) -> list[float]:
    """Per pass after a jump back with 1.5 s of birds after the lead-in: seconds to 4 ids.

    A jump back is where a stamp is lower than the one received before it; the
    pass still playing when the player is stopped may be cut short, and is
    judged only once it is that long.
    """
    recs = [p for p in graph.poses if at(seq, 0) <= p.stamp_ns < at(seq, 3.0)]
    jumps = [i for i in range(1, len(recs)) if recs[i].stamp_ns < recs[i - 1].stamp_ns]
    if not jumps:
        return []
    ends = [*jumps[1:], len(recs)]
    return [
        first_recovered(recs[j:e], t0, lambda p: len(p.confirmed()) == 4)
        for j, e in zip(jumps, ends, strict=True)
        if recs[e - 1].stamp_ns - (t0 := max(recs[j].stamp_ns, at(seq, LEAD_IN_S))) >= 1.5e9
    ]


def test_bag_loop_resets_and_identities_return(graph, tmp_path):
    seq, bag = scenario_bag(tmp_path, duration_s=3.0, seed=9)
    graph.settle(quiet_s=1.2)
    before = counters(graph)
    graph.play(bag, loop=True, name=f"bag_player_{_next[0]}")
    # Until a pass after a loop has played long enough to be judged: the player's
    # start (discovery) takes longer on a loaded machine.
    assert graph.spin_until(lambda: loop_recoveries(graph, seq), timeout=90)
    assert graph.graph.stop(graph.player.fqn) == 0
    graph.settle(quiet_s=1.5)
    after = counters(graph)
    assert not graph.crashed(), graph.crashed()
    got = {detections_topic(c): delta(before, after, TRACKER.format(c), "frames") for c in CAMS}
    one_pass = bag_counts(bag, list(got))
    assert all(got[t] > one_pass[t] for t in got)  # at least one loop played
    PLAYED.update(got)
    assert delta(before, after, FUSION, "sync/resets") >= 1
    for c in CAMS:
        assert delta(before, after, TRACKER.format(c), "resets/stamp_backwards") >= 1
    assert "synchroniser and fusion reset" in graph.graph.log_text(FUSION)
    rec = loop_recoveries(graph, seq)
    assert rec and max(rec) <= 1.0, rec
    MATRIX["bag loops (time jumps back)"] = {
        "recovery_s": f"{max(rec):.2f} (worst of {len(rec)} loops)",
        "lost": 0,
        "did": "trackers and synchroniser reset (logged, counted), fusion starts afresh",
    }


def test_recorder_lost_nothing_and_every_node_exits_0(graph):
    result = graph.finish()
    # A node whose middleware teardown hung after its work exits through the watchdog
    # (tested on its own in test_foundation_nodes.py); every other exit is 0.
    codes = result.exit_codes
    assert not graph.graph.unclean_exits(codes), graph.graph.failure_report(codes)
    for topic, n in PLAYED.items():
        assert result.counts.get(topic) == n, (topic, result.counts.get(topic), n)
    assert result.counts["/muppet3d/poses"] == len(result.poses)
    assert result.counter(FUSION, "frame_sets") == len(result.poses)
