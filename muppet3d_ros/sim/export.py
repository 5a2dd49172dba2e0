"""Write a simulated sequence to disk: calibration, MOT ground truth, a rosbag2 bag, 3D-POP files.

:func:`export` writes into an output directory::

    calibration.yaml            our calibration schema (metres)
    calibration.toml            the same rig as an Anipose calibration.toml (mm)
    ground_truth.npz            every SimSequence array (stamps_ns, camera_stamps_ns,
                                ids, present, poses3d, keypoints2d, visibility,
                                boxes, camera_active; shutter_ns where a camera's
                                shutter is off the nominal instant), see :mod:`.sequence`
    gt/<cam>/gt.txt             MOTChallenge 2D GT: frame,id,x,y,w,h,1,1,1
    gt/<cam>/seqinfo.ini        (1-based frames; no rows while the camera is dropped)
    gt/3d/gt.txt                3D GT of the bottom keel: frame,id,x,y,z (metres)
    bag/                        rosbag2 MCAP bag (metadata v9), unless bag=False

Bag topics (header stamp = the frame's camera stamp, its shutter instant plus
stamp jitter; frame_id = the camera's optical frame; message log time = header
stamp):

- ``/<cam>/image_raw/compressed`` sensor_msgs/CompressedImage JPEG, or
  ``/<cam>/image_raw`` sensor_msgs/Image bgr8 with ``raw_images=True``;
  no image topics with ``images=False``;
- ``/<cam>/camera_info`` sensor_msgs/CameraInfo (latched, once);
- ``/muppet3d/calibration`` muppet3d_ros/RigCalibration (latched, once);
- ``/tf_static`` tf2_msgs/TFMessage (latched): world -> every optical frame;
- ``/<cam>/ground_truth/detections`` muppet3d_ros/Detection2DArray: track_id
  = animal id, keypoint confidence 1 visible / 0 occluded, NaN x, y outside
  the image, score 1;
- ``/ground_truth/poses`` muppet3d_ros/AnimalPose3DArray at the nominal frame
  stamp, frame_id world: one entry per present animal, id = animal id,
  confidence 1, num_views = cameras where the keypoint is visible;
- with ``detections=True`` also ``/<cam>/detections`` Detection2DArray from
  :mod:`.noise` (track_id -1).

During a camera dropout that camera's image and detection topics are silent.
The same sequence and options give byte-identical files.

:func:`export_pop3d` writes the 3D-POP layout (see
:mod:`muppet3d_ros.eval.pop3d`) for reader tests.
"""

from __future__ import annotations

import csv
import pickle
from collections.abc import Callable
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from muppet3d_ros.bag.messages import (
    CALIBRATION_TOPIC,
    JPEG_QUALITY,
    TF_STATIC_TOPIC,
    MessageBuilder,
    camera_info_topic,
    detections_topic,
    image_topic,
)
from muppet3d_ros.bag.writer import BagWriter
from muppet3d_ros.core.calibration import save_calibration
from muppet3d_ros.core.keypoints import BOTTOM_KEEL, KEYPOINT_NAMES, PIGEON
from muppet3d_ros.messages import AnimalPoses
from muppet3d_ros.sim.noise import DetectionNoise, frame_rng, noisy_detections
from muppet3d_ros.sim.render import Renderer
from muppet3d_ros.sim.sequence import SimSequence
from muppet3d_ros.sim.visibility import VISIBLE

GT_POSES_TOPIC = "/ground_truth/poses"


def _gt_poses(msgs: MessageBuilder, seq: SimSequence, t: int) -> Any:
    """The ground-truth AnimalPose3DArray of frame ``t`` (no filter: no velocity, std or head)."""
    views = (seq.visibility[t] == VISIBLE) & seq.camera_active[t][:, None, None]
    present = np.flatnonzero(seq.present[t])
    n, k = len(present), len(KEYPOINT_NAMES)
    poses = AnimalPoses(
        ids=seq.ids[present],
        state=np.ones(n, np.uint8),
        keypoints=seq.poses3d[t, present],
        confidence=np.ones((n, k)),
        num_views=views.sum(axis=0)[present],
        reproj_error=np.zeros(n),
        velocity=np.full((n, k, 3), np.nan),
        position_std=np.full((n, k), np.nan),
        age_s=np.zeros(n),
    )
    cameras = [c for c, on in zip(seq.rig.names, seq.camera_active[t], strict=True) if on]
    return msgs.poses(seq.stamps_ns[t], seq.rig.world_frame, cameras, poses, PIGEON, head=False)


def write_bag(
    seq: SimSequence,
    path: str | Path,
    images: bool = True,
    raw_images: bool = False,
    detections: bool = False,
    noise: DetectionNoise | None = None,
    noise_seed: int | None = None,
    progress: Callable[[int], None] | None = None,
    jpeg_quality: int = JPEG_QUALITY,
) -> dict[str, int]:
    """Write the bag described in the module docstring; returns message counts per topic."""
    msgs = MessageBuilder(jpeg_quality)
    renderer = Renderer(seq.rig, len(seq.ids), seq.scenario.seed) if images else None
    noise_seed = seq.scenario.seed if noise_seed is None else noise_seed
    t0 = int(seq.stamps_ns[0])
    img_type = "sensor_msgs/msg/Image" if raw_images else "sensor_msgs/msg/CompressedImage"
    det_type = "muppet3d_ros/msg/Detection2DArray"
    with BagWriter(path, msgs.ts) as bag:
        bag.add_topic(TF_STATIC_TOPIC, "tf2_msgs/msg/TFMessage", latched=True)
        bag.add_topic(CALIBRATION_TOPIC, "muppet3d_ros/msg/RigCalibration", latched=True)
        for cam in seq.rig:
            bag.add_topic(camera_info_topic(cam.name), "sensor_msgs/msg/CameraInfo", latched=True)
            if images:
                bag.add_topic(image_topic(cam.name, raw_images), img_type)
            bag.add_topic(f"/{cam.name}/ground_truth/detections", det_type)
            if detections:
                bag.add_topic(detections_topic(cam.name), det_type)
        bag.add_topic(GT_POSES_TOPIC, "muppet3d_ros/msg/AnimalPose3DArray")

        bag.write(TF_STATIC_TOPIC, t0, msgs.tf_static(t0, seq.rig))
        bag.write(CALIBRATION_TOPIC, t0, msgs.rig_calibration(t0, seq.rig))
        for cam in seq.rig:
            bag.write(camera_info_topic(cam.name), t0, msgs.camera_info(t0, cam))
        for t in range(seq.n_frames):
            for c, cam in enumerate(seq.rig):
                if not seq.camera_active[t, c]:
                    continue
                stamp = int(seq.camera_stamps_ns[t, c])
                if renderer is not None:
                    image = renderer.render(seq, t, c)
                    msg = (msgs.raw if raw_images else msgs.compressed)(stamp, cam, image)
                    bag.write(image_topic(cam.name, raw_images), stamp, msg)
                gt = msgs.detections(seq.gt_detections(t, c))
                bag.write(f"/{cam.name}/ground_truth/detections", stamp, gt)
                if detections:
                    det = noisy_detections(seq, t, c, frame_rng(noise_seed, t, c), noise)
                    bag.write(detections_topic(cam.name), stamp, msgs.detections(det))
            bag.write(GT_POSES_TOPIC, int(seq.stamps_ns[t]), _gt_poses(msgs, seq, t))
            if progress is not None:
                progress(t)
        return dict(bag.counts)


def _fmt(v: float) -> str:
    return f"{v:.6f}"


def write_mot_ground_truth(seq: SimSequence, out: Path) -> None:
    """MOTChallenge-style 2D GT per camera and 3D bottom-keel GT (see the module docstring)."""
    T = seq.n_frames
    for c, cam in enumerate(seq.rig):
        d = out / "gt" / cam.name
        d.mkdir(parents=True, exist_ok=True)
        rows = []
        for t in range(T):
            if not seq.camera_active[t, c]:
                continue
            for a in np.flatnonzero(np.isfinite(seq.boxes[t, c, :, 0])):
                x1, y1, x2, y2 = seq.boxes[t, c, a]
                xywh = ",".join(_fmt(v) for v in (x1, y1, x2 - x1, y2 - y1))
                rows.append(f"{t + 1},{seq.ids[a]},{xywh},1,1,1")
        (d / "gt.txt").write_text("".join(r + "\n" for r in rows))
        (d / "seqinfo.ini").write_text(
            "[Sequence]\n"
            f"name={cam.name}\nimDir=img1\nframeRate={seq.scenario.fps:g}\nseqLength={T}\n"
            f"imWidth={cam.width}\nimHeight={cam.height}\nimExt=.jpg\n"
        )
    d3 = out / "gt" / "3d"
    d3.mkdir(parents=True, exist_ok=True)
    rows = [
        f"{t + 1},{seq.ids[a]},{','.join(_fmt(v) for v in seq.poses3d[t, a, BOTTOM_KEEL])}"
        for t in range(T)
        for a in np.flatnonzero(seq.present[t])
    ]
    (d3 / "gt.txt").write_text("".join(r + "\n" for r in rows))


def save_ground_truth(seq: SimSequence, path: Path) -> None:
    """Every ground-truth array of ``seq`` in one ``.npz``."""
    # Only free-running rigs add the shutter instants, so a synchronised rig's
    # recording (bags/sample) regenerates byte for byte.
    free_running = not np.array_equal(
        seq.shutter_ns, np.repeat(seq.stamps_ns[:, None], len(seq.rig), 1)
    )
    shutter = {"shutter_ns": seq.shutter_ns} if free_running else {}
    with path.open("wb") as f:
        np.savez_compressed(
            f,
            stamps_ns=seq.stamps_ns,
            camera_stamps_ns=seq.camera_stamps_ns,
            ids=seq.ids,
            present=seq.present,
            poses3d=seq.poses3d,
            keypoints2d=seq.keypoints2d,
            visibility=seq.visibility,
            boxes=seq.boxes,
            camera_active=seq.camera_active,
            camera_names=np.array(seq.rig.names),
            **shutter,
        )


def export(
    seq: SimSequence,
    out: str | Path,
    bag: bool = True,
    images: bool = True,
    raw_images: bool = False,
    detections: bool = False,
    noise: DetectionNoise | None = None,
    progress: Callable[[int], None] | None = None,
    jpeg_quality: int = JPEG_QUALITY,
) -> dict[str, int]:
    """Write everything listed in the module docstring under ``out``; returns bag message counts."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    save_calibration(seq.rig, out / "calibration.yaml")
    save_calibration(seq.rig, out / "calibration.toml")
    save_ground_truth(seq, out / "ground_truth.npz")
    write_mot_ground_truth(seq, out)
    if not bag:
        return {}
    return write_bag(seq, out / "bag", images, raw_images, detections, noise, progress=progress)


def export_pop3d(
    seq: SimSequence,
    root: str | Path,
    sequence: int = 1,
    date: str = "20260101",
    videos: bool = False,
) -> Path:
    """Write ``seq`` in the 3D-POP layout under ``root``; returns the sequence directory.

    Cameras ``cam{k}`` become ``Cam{k+1}`` as in 3D-POP; birds are named
    ``B{id}``; calibration pickles and 3D keypoints are in millimetres;
    CSV ``frame`` numbers are 0-based video frames; empty cells where
    missing (absent animal, keypoint outside the image). Videos (mp4v) are
    rendered only with ``videos=True``. The trial name is the sequence
    directory's name.
    """
    root = Path(root)
    n = len(seq.ids)
    name = f"Sequence{sequence}_n{n:02d}_{date}"
    seq_dir = root / f"Pigeon{n:02d}" / name
    for sub in ("Annotation", "CalibrationInfo", "Videos"):
        (seq_dir / sub).mkdir(parents=True, exist_ok=True)
    birds = [f"B{i}" for i in seq.ids]
    with (root / "Pop3DMetadata.csv").open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["Sequence", "ViconTrial", "SonyVideoName", "IndividualNum", "Date", "Subjects"])
        w.writerow([sequence, name, name, n, date, ";".join(birds)])

    def cell(v: float) -> str:
        return "" if not np.isfinite(v) else f"{v:.4f}"

    def write_csv(path: Path, columns: list[str], values: np.ndarray) -> None:
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["frame", *columns])
            for t, row in enumerate(values):
                w.writerow([t, *(cell(v) for v in row)])

    T = seq.n_frames
    kp3_cols = [f"{b}_{k}_{ax}" for b in birds for k in KEYPOINT_NAMES for ax in "xyz"]
    kp2_cols = [f"{b}_{k}_{ax}" for b in birds for k in KEYPOINT_NAMES for ax in "xy"]
    box_cols = [f"{b}_BBox_{ax}" for b in birds for ax in ("x", "y", "w", "h")]
    renderer = Renderer(seq.rig, n, seq.scenario.seed) if videos else None
    for c, cam in enumerate(seq.rig):
        stem = seq_dir / "CalibrationInfo" / f"{name}-Cam{c + 1}"
        with open(f"{stem}-Intrinsics.p", "wb") as f:
            pickle.dump((cam.K.copy(), cam.dist[:5].reshape(1, 5).copy()), f)
        with open(f"{stem}-Extrinsics.p", "wb") as f:
            pickle.dump((cam.rvec.reshape(3, 1), (cam.t * 1000.0).reshape(3, 1)), f)
        ann = seq_dir / "Annotation" / f"{name}-Cam{c + 1}"
        write_csv(Path(f"{ann}-Keypoint3D.csv"), kp3_cols, seq.poses3d.reshape(T, -1) * 1000.0)
        inside = seq.visibility[:, c] != 0
        kp2 = np.where(inside[..., None], seq.keypoints2d[:, c], np.nan)
        write_csv(Path(f"{ann}-Keypoint2D.csv"), kp2_cols, kp2.reshape(T, -1))
        write_csv(Path(f"{ann}-Keypoint2DFiltered.csv"), kp2_cols, kp2.reshape(T, -1))
        b = seq.boxes[:, c]
        xywh = np.concatenate([b[..., :2], b[..., 2:] - b[..., :2]], axis=-1)
        write_csv(Path(f"{ann}-BBox.csv"), box_cols, xywh.reshape(T, -1))
        if renderer is not None:
            vw = cv2.VideoWriter(
                str(seq_dir / "Videos" / f"{name}-Cam{c + 1}.mp4"),
                cv2.VideoWriter_fourcc(*"mp4v"),
                seq.scenario.fps,
                (cam.width, cam.height),
            )
            for t in range(T):
                vw.write(renderer.render(seq, t, c))
            vw.release()
    return seq_dir
