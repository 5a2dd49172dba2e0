"""Draw one frame of every camera side by side, with keypoints, skeleton, boxes and ids.

``muppet3d contact-sheet BAG_OR_DIR --out sheet.png [--frame N]`` reads a
rosbag2 bag (or a ``muppet3d sim`` output directory holding ``bag/``), takes
frame ``N`` of the first camera's image stream and, for every camera, its image
at that stamp with ``/<cam>/ground_truth/detections`` drawn on it (else
``/<cam>/detections``): filled dots for visible keypoints, rings for occluded
ones, the skeleton of :data:`muppet3d_ros.core.keypoints.SKELETON`, the box and
the track id.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import cv2
import numpy as np

from muppet3d_ros.bag.reader import BagError, BagReader
from muppet3d_ros.core.detections import Detections
from muppet3d_ros.core.keypoints import SKELETON
from muppet3d_ros.nodes.convert import detections_from_msg

_COLORS = np.array(
    [[60, 180, 255], [255, 120, 40], [90, 220, 90], [230, 80, 230], [40, 40, 230],
     [230, 230, 40], [160, 100, 40], [40, 160, 160], [200, 200, 200], [120, 40, 160]]
)  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("bag", type=Path, help="bag directory, .mcap file or sim output directory")
    parser.add_argument("--out", type=Path, required=True, help="PNG to write")
    parser.add_argument("--frame", type=int, default=0, help="frame index (default 0)")


def _bag_path(path: Path) -> Path:
    return path / "bag" if (path / "bag").is_dir() else path


def _image(reader: BagReader, msg, msgtype: str) -> np.ndarray:
    if msgtype.endswith("CompressedImage"):
        return cv2.imdecode(np.asarray(msg.data, np.uint8), cv2.IMREAD_COLOR)
    data = np.asarray(msg.data, np.uint8)
    channels = {"bgr8": 3, "rgb8": 3, "mono8": 1}.get(msg.encoding)
    if channels is None:
        raise BagError(f"image encoding {msg.encoding!r} not supported; use bgr8, rgb8 or mono8")
    img = data.reshape(msg.height, msg.step)[:, : msg.width * channels]
    img = img.reshape(msg.height, msg.width, channels)
    if msg.encoding == "rgb8":
        return img[..., ::-1].copy()
    return cv2.cvtColor(img, cv2.COLOR_GRAY2BGR) if channels == 1 else img.copy()


def draw_detections(image: np.ndarray, det: Detections) -> np.ndarray:
    """``image`` with the detections drawn on it (a copy)."""
    out = image.copy()
    scale = max(1, round(out.shape[1] / 640))
    for k in range(len(det)):
        tid = int(det.track_ids[k])
        color = tuple(int(v) for v in _COLORS[tid % len(_COLORS)]) if tid >= 0 else (255, 255, 255)
        kp = det.keypoints[k]
        for a, b in SKELETON:
            if np.isfinite(kp[[a, b], :2]).all():
                pa = tuple(np.round(kp[a, :2]).astype(int))
                pb = tuple(np.round(kp[b, :2]).astype(int))
                cv2.line(out, pa, pb, color, scale, cv2.LINE_AA)
        for x, y, conf in kp:
            if np.isfinite(x) and np.isfinite(y):
                p = (round(x), round(y))
                cv2.circle(out, p, 2 * scale, color, -1 if conf >= 0.5 else scale, cv2.LINE_AA)
        x1, y1, x2, y2 = np.round(det.boxes[k]).astype(int)
        cv2.rectangle(out, (x1, y1), (x2, y2), color, 1)
        if tid >= 0:
            cv2.putText(out, str(tid), (x1, max(y1 - 3, 10)), cv2.FONT_HERSHEY_SIMPLEX,
                        0.4 * scale, color, scale, cv2.LINE_AA)  # fmt: skip
    return out


def contact_sheet(bag: Path, frame: int) -> np.ndarray:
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
                images.setdefault(cam, (abs(m.stamp_ns - stamp), _image(reader, msg, m.msgtype)))
            elif m.topic == ann_topics.get(cam):
                dets.setdefault(cam, detections_from_msg(msg)[0])
    tiles = []
    size = next(iter(images.values()))[1].shape if images else (360, 640, 3)
    for cam in cams:
        img = images[cam][1] if cam in images else np.zeros(size, np.uint8)
        if cam in dets:
            img = draw_detections(img, dets[cam])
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
        sheet = contact_sheet(args.bag, args.frame)
    except BagError as exc:
        print(f"muppet3d contact-sheet: {exc}", file=sys.stderr)
        return 2
    args.out.parent.mkdir(parents=True, exist_ok=True)
    cv2.imwrite(str(args.out), sheet)
    print(f"wrote {args.out} ({sheet.shape[1]}x{sheet.shape[0]})")
    return 0
