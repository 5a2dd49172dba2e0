"""``muppet3d demo``: the real node graph replays a bag, then a report with pictures.

Steps: start the pose node (batching all cameras), a tracker node per camera,
the fusion node, the example pose follower and a recorder, each in its
process or all inside one ``graph_node`` (``--processes``, default from
``config/graph.yaml``); play the
bag's images and calibration, paced so that every frame set is fused however
fast the machine is (``--realtime``: at the recorded rate, the pose node
shedding whole frame sets when it cannot keep up); read the recorded 3D poses
back, score them against the bag's ground truth (when it has one) and draw
what happened. The headline gives the share of frame sets fused, the sets
shed, the rate the graph sustained and the clock warnings, beside the scores.

Every node gets ``--skeleton`` (default pigeon). A bag with ground truth is
the simulator's: the fusion is given its world frame (z up, floor at 0) rather
than estimating it.
"""

from __future__ import annotations

import argparse
import os
import random
import shutil
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np
import yaml

from ..bag.reader import BagReader
from ..core.camera import Rig
from ..core.detections import Detections
from ..core.identity import MODES
from ..core.images import decode_image
from ..core.keypoints import PIGEON, Skeleton, SkeletonError, load_skeleton
from ..draw import draw_detections
from ..eval.bag_truth import GT_POSES_TOPIC, place_tracks3d, read_bag_truth
from ..eval.offline import write_outputs
from ..eval.recorded import POSES_TOPIC, RecordedPoses, read_recorded_poses
from ..eval.report import evaluate, tracks3d_from_outputs
from ..live.graph import (
    LocalGraph,
    NodeSpec,
    load_graph_config,
    node_specs,
    player_spec,
    share_dir,
)
from ..offline.pipeline import SIMULATOR_WORLD, PipelineResult, bag_rig

RECORDED = [POSES_TOPIC, "/muppet3d/identities", "/muppet3d/markers", "/pose_follower/head_pose"]


def say(text: str) -> None:
    print(f"[demo] {text}", flush=True)


def _player_progress(graph: LocalGraph, player: str) -> str:
    lines = [
        line
        for line in graph.log_text(player).splitlines()
        if "[bag_player]" in line and "%" in line
    ]
    return lines[-1].strip() if lines else "starting"


@dataclass
class DemoOptions:
    """How the demo runs the graph."""

    rate: float = 1.0
    mode: str = ""
    compressed: bool = True
    weights: str = ""
    # One process (graph_node) or one process per node.
    one_process: bool = False
    # Paced replay (every frame set fused, whatever the machine's speed) or real
    # time (the pose node sheds whole frame sets when it cannot keep up).
    paced: bool = True
    # Keypoint layout of every node: a shipped skeleton's name or a skeleton YAML path.
    skeleton: str = "pigeon"
    # The fusion's world frame where the bag's is known (the simulator's), as
    # dotted algorithm settings (SIMULATOR_WORLD); empty: from the calibration or estimated.
    world: dict[str, object] = field(default_factory=dict)


def _overrides(opts: DemoOptions) -> dict[str, dict[str, object]]:
    fusion: dict[str, object] = {f"algorithm.{k}": v for k, v in opts.world.items()}
    if opts.mode:
        fusion["mode"] = opts.mode
    overrides = {"fusion_node": fusion} if fusion else {}
    if opts.weights:
        overrides["pose_node"] = {"weights": opts.weights}
    return overrides


def _wait_for_player(graph: LocalGraph, proc, player: str) -> None:
    last = 0.0
    while proc.poll() is None:
        time.sleep(0.5)
        if time.monotonic() - last > 5:
            last = time.monotonic()
            say(f"player: {_player_progress(graph, player)}")
        dead = {k: c for k, c in graph.dead().items() if k != player}
        if dead:
            raise RuntimeError(f"nodes died during the replay: {dead}; see {graph.log_dir}")
    if proc.returncode != 0:
        raise RuntimeError(f"{player} exited {proc.returncode}; see {graph.log_dir}")


def run_graph(bag: Path, out: Path, opts: DemoOptions) -> Path:
    """Replay ``bag`` through the graph; returns the recorded output bag."""
    rig = bag_rig(bag)
    cameras = rig.names
    env = {
        "ROS_DOMAIN_ID": os.environ.get("ROS_DOMAIN_ID", str(random.randint(1, 101))),
        "ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST",
    }
    recorded = out / "output_bag"
    if recorded.exists():
        say(f"replacing the output bag of an earlier run in {recorded}")
        shutil.rmtree(recorded)
    topics = RECORDED + [f"/{c}/{kind}" for c in cameras for kind in ("detections", "tracks")]
    graph = LocalGraph(out / "logs", env)
    pacing = "paced" if opts.paced else "real time, shedding load"
    if opts.one_process:
        overrides = out / "logs" / "overrides.yaml"
        overrides.write_text(
            yaml.safe_dump(
                {f"/{name}": {"ros__parameters": p} for name, p in _overrides(opts).items()}
            )
        )
        spec = NodeSpec(
            "graph_node",
            "graph_node",
            params={
                "cameras": cameras,
                "compressed": opts.compressed,
                "bag": str(bag),
                "rate": opts.rate,
                "paced": opts.paced,
                "record": str(recorded),
                "record_topics": topics,
                "follower": True,
                "skeleton": opts.skeleton,
                "params_file": str(overrides),
            },
        )
        say(f"starting graph_node (all nodes in one process), ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}")
        say(f"playing {bag} at rate {opts.rate:g}, {pacing} (images -> pose -> SORT -> fusion)")
        try:
            _wait_for_player(graph, graph.start(spec), "/graph_node")
        finally:
            codes = graph.stop_all()
        return recorded
    specs = node_specs(
        cameras=cameras,
        calibration="",
        compressed=opts.compressed,
        overrides=_overrides(opts),
        paced=opts.paced,
    )
    specs += [NodeSpec("pose_follower", "pose_follower")]
    for spec in specs:  # pose, tracker, fusion nodes and follower: each reads keypoints
        spec.params["skeleton"] = opts.skeleton
    specs += [
        NodeSpec(
            "bag_recorder",
            "bag_recorder",
            params={"output": str(recorded), "topics": topics, "discovery_period": 0.2},
        ),
    ]
    say(f"starting {len(specs)} nodes, ROS_DOMAIN_ID={env['ROS_DOMAIN_ID']}, logs: {graph.log_dir}")
    graph.start_all(specs)
    try:
        missing = graph.wait_joined([s.fqn for s in specs], timeout=120)
        if missing or graph.dead():
            raise RuntimeError(
                f"nodes did not start: {missing or graph.dead()}; see {graph.log_dir}"
            )
        # Every link between the nodes matched, so that the first frame sets are not lost.
        links = {f"/{c}/tracker_node": [f"publishers/{c}/detections"] for c in cameras}
        links["/fusion_node"] = [f"publishers/{c}/tracks" for c in cameras]
        links["/fusion_node"].append("subscribers/muppet3d/poses")
        unmatched = graph.wait_matched(links, timeout=120)
        if unmatched:
            raise RuntimeError(f"links never matched: {unmatched}; see {graph.log_dir}")
        player = player_spec(bag, specs, cameras, opts.compressed, rate=opts.rate, paced=opts.paced)
        say(f"playing {bag} at rate {opts.rate:g}, {pacing} (images -> pose -> SORT -> fusion)")
        _wait_for_player(graph, graph.start(player), "/bag_player")
        if not opts.paced:
            time.sleep(3.0)  # the last frames are still in the pose node and the fusion node
        say("replay done; stopping the graph, the recorder last")
    finally:
        codes = graph.stop_all()
    if codes.get("/bag_recorder", 0) != 0:
        raise RuntimeError(f"bag_recorder exited {codes['/bag_recorder']}; see {graph.log_dir}")
    bad = {k: c for k, c in codes.items() if c != 0}
    if bad:
        say(f"warning: nodes exited with {bad}; see {graph.log_dir}")
    return recorded


def clock_warnings(log_dir: Path) -> int:
    """Clock-offset warnings the fusion logged during the run."""
    return sum(
        path.read_text(errors="replace").count("clock (PTP/NTP)")
        for path in Path(log_dir).glob("*.log")
    )


def plot_trajectories(
    poses: list[RecordedPoses], path: Path, truth=None, skeleton: Skeleton = PIGEON
) -> None:
    """Top and side views of every identity's anchor keypoint, one colour per identity."""
    anchor = skeleton.anchor
    fig, (top, side) = plt.subplots(1, 2, figsize=(12, 5))
    ids = sorted({int(i) for p in poses for i in p.ids})
    cmap = plt.get_cmap("tab20")
    for n, gid in enumerate(ids):
        pts = np.array(
            [p.keypoints[p.ids == gid][0, anchor] for p in poses if (p.ids == gid).any()]
        )
        color = cmap(n % 20)
        top.plot(pts[:, 0], pts[:, 1], "-", color=color, lw=1.2, label=f"id {gid}")
        side.plot(pts[:, 0], pts[:, 2], "-", color=color, lw=1.2)
    if truth is not None:
        gt = truth.poses3d[:, :, anchor]
        for a in range(gt.shape[1]):
            top.plot(gt[:, a, 0], gt[:, a, 1], ":", color="0.5", lw=0.8)
    top.set(
        title=f"top view (x, y), {skeleton.keypoints[anchor]}; dotted: ground truth",
        xlabel="x (m)",
        ylabel="y (m)",
        aspect="equal",
    )
    side.set(title="side view (x, z)", xlabel="x (m)", ylabel="z (m)")
    top.legend(fontsize=7, ncol=2, loc="upper right")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reprojection_sheet(
    bag: Path, rig: Rig, poses: list[RecordedPoses], path: Path, skeleton: Skeleton = PIGEON
) -> int:
    """The views of the middle frame with the fused 3D poses reprojected; returns its stamp."""
    frame = poses[len(poses) // 2]
    images: dict[str, np.ndarray] = {}
    window = 20_000_000
    with BagReader(bag) as reader:
        topics = [t for t in reader.topics if t.endswith(("/image_raw/compressed", "/image_raw"))]
        for m in reader.messages(
            topics, start_ns=frame.stamp_ns - window, stop_ns=frame.stamp_ns + window + 1
        ):
            cam = m.topic.split("/")[1]
            msg = reader.decode(m)
            images.setdefault(cam, decode_image(msg, m.msgtype))
    tiles = []
    for cam in rig:
        img = images.get(cam.name, np.zeros((cam.height, cam.width, 3), np.uint8))
        uv = cam.project(frame.keypoints)  # (M, K, 2)
        kp = np.concatenate([uv, np.ones((*uv.shape[:2], 1))], axis=-1)
        boxes = np.stack([np.nanmin(uv, axis=1), np.nanmax(uv, axis=1)], axis=1).reshape(-1, 4)
        ok = np.isfinite(boxes).all(axis=1)
        det = Detections(
            boxes[ok], np.ones(ok.sum()), kp[ok], frame.ids[ok], keypoint_names=skeleton.keypoints
        )
        img = draw_detections(img, det, skeleton)
        cv2.putText(
            img,
            f"{cam.name}: fused 3D reprojected",
            (8, 22),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.6,
            (255, 255, 255),
            2,
        )
        tiles.append(img)
    rows = [np.hstack(tiles[i : i + 2]) for i in range(0, len(tiles) - 1, 2)]
    if len(tiles) % 2:
        rows.append(np.hstack([tiles[-1], np.zeros_like(tiles[-1])]))
    cv2.imwrite(str(path), np.vstack(rows))
    return frame.stamp_ns


def live_figures(poses: list[RecordedPoses], frame_sets: int) -> dict:
    """Share of the bag's frame sets fused, sets shed, and the rate the graph sustained."""
    received = sorted(p.received_ns for p in poses)
    span = (received[-1] - received[0]) * 1e-9 if len(received) > 1 else 0.0
    return {
        "frame_sets": frame_sets,
        "fused": len(poses),
        "fused_share": len(poses) / frame_sets if frame_sets else 0.0,
        "shed": sum(p.frame_sets_shed for p in poses),
        "rate_hz": (len(received) - 1) / span if span > 0 else 0.0,
    }


def report(bag: Path, out: Path, recorded: Path, skeleton: Skeleton = PIGEON) -> dict:
    """tracks3d.csv, metrics (if the bag has ground truth), pictures and report.md."""
    poses = read_recorded_poses(recorded, skeleton=skeleton)
    if not poses:
        raise RuntimeError(f"{recorded} holds no {POSES_TOPIC} messages: nothing was fused")
    rig = bag_rig(bag)
    tracks = tracks3d_from_outputs(poses)
    with BagReader(bag) as reader:
        has_truth = GT_POSES_TOPIC in reader.topics
        images = [t for t in reader.topics if t.endswith(("/image_raw/compressed", "/image_raw"))]
        counts = [reader.topics[t].message_count for t in images]
        # One capture per frame of the camera that recorded the most.
        n_images, frame_sets = sum(counts), max(counts, default=0)
    truth = read_bag_truth(bag, skeleton=skeleton) if has_truth else None
    frame_of = truth.frame_of if truth else (lambda s: np.arange(len(s)))
    write_outputs(out, PipelineResult([], {}, {}, []), tracks, frame_of, skeleton)
    metrics: dict = {"live": live_figures(poses, frame_sets)}
    if truth is not None:
        pred3d, pred_ids, _ = place_tracks3d(truth, tracks)
        metrics |= evaluate(
            out / "eval",
            gt3d=truth.poses3d,
            gt_ids=truth.ids,
            pred3d=pred3d,
            pred_ids=pred_ids,
            meta={"input": str(bag), "live_graph": True, "skeleton": skeleton.name},
            skeleton=skeleton,
        )
    plot_trajectories(poses, out / "trajectories.png", truth, skeleton)
    stamp = reprojection_sheet(bag, rig, poses, out / "reprojection.png", skeleton)
    with BagReader(recorded) as reader:
        counts = {t: i.message_count for t, i in sorted(reader.topics.items())}
    lines = [
        "# muppet3d demo",
        "",
        f"Input: `{bag}` ({n_images} images, {len(rig)} cameras). The live graph "
        "(pose_node -> tracker_node per camera -> fusion_node, over DDS) produced "
        f"{len(poses)} fused frame sets with {len(np.unique(tracks.ids[tracks.ids >= 0]))} "
        "identities.",
        "",
        "Recorded output bag (`output_bag/`), messages per topic:",
        "",
        "| topic | messages |",
        "|---|---|",
        *[f"| `{t}` | {n} |" for t, n in counts.items()],
        "",
        "## 3D trajectories",
        "",
        "![trajectories](trajectories.png)",
        "",
        f"## Fused 3D poses reprojected into the cameras (stamp {stamp})",
        "",
        "![reprojection](reprojection.png)",
        "",
    ]
    live = metrics["live"]
    lines += [
        "## The live graph",
        "",
        f"{live['fused']} of {live['frame_sets']} frame sets fused "
        f"({100 * live['fused_share']:.1f} %), {live['shed']} shed by the pose node, at a "
        f"sustained {live['rate_hz']:.1f} frame sets/s.",
        "",
    ]
    if "track3d" in metrics:
        o, t = metrics["pose3d"]["overall"], metrics["track3d"]
        lines += [
            "## Against the ground truth in the bag",
            "",
            f"3D MOTA {t['MOTA']:.3f}, IDF1 {t['IDF1']:.3f}, ID switches {t['IDS']}, "
            f"HOTA {t['HOTA']:.3f}; keypoint RMSE {1000 * o['rmse']:.1f} mm, median "
            f"{1000 * o['median']:.1f} mm, PCK05 {100 * o['pck05']:.1f} %, PCK10 "
            f"{100 * o['pck10']:.1f} %. Full report: [eval/report.md](eval/report.md).",
            "",
        ]
    lines += [
        f"Keypoints ({skeleton.num_keypoints}, skeleton {skeleton.name}): "
        f"{', '.join(skeleton.keypoints)}.",
        "",
    ]
    (out / "report.md").write_text("\n".join(lines))
    return metrics


def run_demo(bag: Path, out: Path, opts: DemoOptions) -> int:
    out.mkdir(parents=True, exist_ok=True)
    start = time.monotonic()
    recorded = run_graph(bag, out, opts)
    say(f"graph finished in {time.monotonic() - start:.0f} s; writing the report")
    metrics = report(bag, out, recorded, load_skeleton(opts.skeleton))
    say(f"report:      {out / 'report.md'}")
    say(f"output bag:  {recorded}")
    say(f"3D tracks:   {out / 'tracks3d.csv'}")
    say(f"pictures:    {out / 'trajectories.png'}, {out / 'reprojection.png'}")
    live = metrics["live"]
    say(
        f"graph: {'one process' if opts.one_process else 'one process per node'}, "
        f"{'paced' if opts.paced else 'real time'}; {live['fused']}/{live['frame_sets']} frame "
        f"sets fused ({100 * live['fused_share']:.1f} %), {live['shed']} shed, sustained "
        f"{live['rate_hz']:.1f} frame sets/s; clock-offset warnings: {clock_warnings(out / 'logs')}"
    )
    if "track3d" in metrics:
        o, t = metrics["pose3d"]["overall"], metrics["track3d"]
        say(
            f"headline: 3D MOTA {t['MOTA']:.3f}, IDF1 {t['IDF1']:.3f}, IDS {t['IDS']}, "
            f"RMSE {1000 * o['rmse']:.1f} mm, median {1000 * o['median']:.1f} mm, "
            f"PCK10 {100 * o['pck10']:.1f} % (paper: MOTA 0.85, median 7.0 mm, PCK10 92.5 %)"
        )
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--bag", type=Path, default=share_dir() / "bags" / "sample" / "bag", help="bag to replay"
    )
    parser.add_argument("--out", type=Path, default=Path("out/demo"), help="output directory")
    parser.add_argument(
        "--rate",
        type=float,
        default=1.0,
        help="replay speed (default 1: recorded timing, slower where the graph cannot keep up)",
    )
    parser.add_argument(
        "--realtime",
        action="store_true",
        help="replay at --rate whatever the graph manages: the pose node sheds whole frame sets "
        "(default: paced, every frame set is fused)",
    )
    parser.add_argument(
        "--processes",
        choices=("one", "many"),
        default="one" if load_graph_config().get("one_process", False) else "many",
        help="one: every node in one graph_node process; many: one process per node "
        "(default: config/graph.yaml's one_process)",
    )
    parser.add_argument(
        "--mode",
        choices=MODES,
        default="",
        help="identity mode (default: config/fusion.yaml's)",
    )
    parser.add_argument("--raw-images", action="store_true", help="play image_raw, not compressed")
    parser.add_argument("--weights", default="", help="pose model weights (default: shipped)")
    parser.add_argument(
        "--skeleton",
        default="pigeon",
        help="keypoint layout of every node: a shipped skeleton or a skeleton YAML (default: "
        "pigeon); the pose model must detect its keypoints",
    )


def run(args: argparse.Namespace) -> int:
    if not args.bag.exists():
        print(
            f"muppet3d demo: no bag at {args.bag}; pass --bag (see bags/README.md)", file=sys.stderr
        )
        return 2
    try:
        load_skeleton(args.skeleton)  # a wrong name or file stops here, not in every node
        with BagReader(args.bag) as reader:
            simulated = GT_POSES_TOPIC in reader.topics
        opts = DemoOptions(
            rate=args.rate,
            mode=args.mode,
            compressed=not args.raw_images,
            weights=args.weights,
            one_process=args.processes == "one",
            paced=not args.realtime,
            # Nodes may run elsewhere than here: a file is given by its absolute path.
            skeleton=str(Path(args.skeleton).resolve())
            if Path(args.skeleton).is_file()
            else args.skeleton,
            world=dict(SIMULATOR_WORLD) if simulated else {},
        )
        return run_demo(args.bag, args.out, opts)
    except (RuntimeError, SkeletonError) as exc:
        print(f"muppet3d demo: {exc}", file=sys.stderr)
        return 1
