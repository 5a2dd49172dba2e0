"""Draw one frame of every camera side by side, with keypoints, skeleton, boxes and ids.

``muppet3d contact-sheet BAG_OR_DIR --out sheet.png [--frame N] [--skeleton NAME]``
reads a rosbag2 bag (or a ``muppet3d sim`` output directory holding ``bag/``),
takes frame ``N`` of the first camera's image stream and, for every camera, its
image at that stamp with ``/<cam>/ground_truth/detections`` drawn on it (else
``/<cam>/detections``): filled dots for visible keypoints, rings for occluded
ones, the edges of the skeleton (``--skeleton``, default pigeon; the detections'
keypoints are taken by the names they carry), the box and the track id.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from muppet3d_ros.bag.reader import BagError, BagReader
from muppet3d_ros.core.images import decode_image
from muppet3d_ros.core.keypoints import PIGEON, Skeleton, SkeletonError, load_skeleton
from muppet3d_ros.draw import draw_detections
from muppet3d_ros.messages import KEYPOINT_NAMES_MISMATCH, detections_from_msg


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="bag directory, .mcap file or sim output directory")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--frame", type=int, default=0, help="frame index (default 0)")
    parser.add_argument(
        "--skeleton",
        default="pigeon",
        help="shipped skeleton name or skeleton YAML (default pigeon)",
    )


def _bag_path(path: Path) -> Path:
    return path / "bag" if (path / "bag").is_dir() else path


def contact_sheet(bag: Path, frame: int, skeleton: Skeleton = PIGEON) -> np.ndarray:
    """The tiled, annotated views of frame ``frame`` (BGR image)."""
    with BagReader(_bag_path(bag)) as reader:
        image_topics = sorted(
            t
            for t in reader.topics
            if t.endswith("/image_raw/compressed") or t.endswith("/image_raw")
        )
        if not image_topics:
            raise BagError(f"{bag}: no /<cam>/image_raw[/compressed] topics; nothing to draw")
        first = [m.stamp_ns for m in reader.messages([image_topics[0]])]
        if not 0 <= frame < len(first):
            raise BagError(f"{bag}: frame {frame} out of range; {image_topics[0]} has {len(first)}")
        stamp = first[frame]
        cams = [t.split("/")[1] for t in image_topics]
        ann_topics = {}
        for cam in cams:
            for name in (f"/{cam}/ground_truth/detections", f"/{cam}/detections"):
                if name in reader.topics:
                    ann_topics[cam] = name
                    break
        window = 20_000_000  # half a frame at 25 fps: covers stamp jitter
        images, dets = {}, {}
        topics = image_topics + list(ann_topics.values())
        for m in reader.messages(topics, start_ns=stamp - window, stop_ns=stamp + window + 1):
            cam = m.topic.split("/")[1]
            msg = reader.decode(m)
            if m.topic in image_topics:
                images.setdefault(cam, (abs(m.stamp_ns - stamp), decode_image(msg, m.msgtype)))
            elif m.topic == ann_topics.get(cam):
                det, problems = detections_from_msg(msg, skeleton)
                for problem in problems:
                    if problem.reason == KEYPOINT_NAMES_MISMATCH:
                        raise BagError(f"{bag}, {m.topic}: {problem}; pass --skeleton")
                dets.setdefault(cam, det)
    tiles = []
    size = next(iter(images.values()))[1].shape if images else (360, 640, 3)
    for cam in cams:
        img = images[cam][1] if cam in images else np.zeros(size, np.uint8)
        if cam in dets:
            img = draw_detections(img, dets[cam], skeleton)
        label = cam if cam in images else f"{cam} (no image)"
        cv2.putText(img, label, (8, 22), cv2.FONT_HERSHEY_SIMPLEX, 0.6, (255, 255, 255), 2)
        tiles.append(cv2.resize(img, (size[1], size[0])))
    cols = 2 if len(tiles) > 1 else 1
    while len(tiles) % cols:
        tiles.append(np.zeros_like(tiles[0]))
    rows = [np.hstack(tiles[i : i + cols]) for i in range(0, len(tiles), cols)]
    return np.vstack(rows)


def run(args: argparse.Namespace) -> int:
    try:
        sheet = contact_sheet(args.bag, args.frame, load_skeleton(args.skeleton))
    except (BagError, SkeletonError) as exc:
        print(f"muppet3d contact-sheet: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), sheet)
    print(f"wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")
    return 0
