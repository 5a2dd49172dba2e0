"""A 3D-POP data set written from a simulated sequence, in the data set's own layout.

The files are those upstream's reader opens for a training split
(``POP3D_Reader/Trial.py``: ``Trial.__init__``, ``GenerateFileNames(Type)``,
``loadCamObjects``, ``load3DPopTrainingSet``), named and shaped as the published
files are (``Examples/Dataset Structure.ipynb``)::

    Pop3DMetadata.csv                                     Sequence, ViconTrial, ...
    Pigeon02/Sequence11_n02_01072022/
        CalibrationInfo/{Trial}-Cam{1..4}-Intrinsics.p    (3x3 K, 1x5 distortion)
        CalibrationInfo/{Trial}-Cam{1..4}-Extrinsics.p    (3x1 rvec, 3x1 tvec mm)
        TrainingSplit/{Train,Val,Test}/{Trial}-Cam{k}.mp4
        TrainingSplit/{Train,Val,Test}/{Trial}-Cam{k}-{BBox,Keypoint2D,
                                        Keypoint2DFiltered,Keypoint3D}.csv

CSVs as pandas writes them (an unnamed index column first), ``frame`` counting each
split video's frames from 0, motion-capture marker columns before the keypoints.
``Keypoint2DFiltered`` is ``Keypoint2D`` moved by :data:`FILTER_SHIFT_PX`, so a test
can tell which one was read.
"""

from __future__ import annotations

import pickle
from pathlib import Path

import cv2
import numpy as np
import pandas as pd

from muppet3d_ros.core.keypoints import KEYPOINT_NAMES
from muppet3d_ros.sim.render import Renderer
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import SimSequence, generate

BIRDS = ["452_0107", "484_0107"]
SEQUENCE, DATE = 11, "01072022"
TRIAL = f"Sequence{SEQUENCE}_n{len(BIRDS):02d}_{DATE}"
WIDTH, HEIGHT = 320, 192
# Consecutive chunks of the simulated frames, in the data set's order.
SPLIT_FRAMES = {"Train": range(0, 30), "Val": range(30, 45), "Test": range(45, 60)}
FILTER_SHIFT_PX = 0.5
MARKERS = ("bp1", "bp2", "hd1")


def simulate() -> SimSequence:
    """Two birds, four cameras, 2 s at 30 fps."""
    return generate(Scenario(n_animals=len(BIRDS), duration_s=2.0, width=WIDTH, height=HEIGHT))


def _table(frames: np.ndarray, columns: dict[str, np.ndarray]) -> pd.DataFrame:
    return pd.DataFrame({"frame": frames, **columns})


def _points(values: np.ndarray, axes: str, rng: np.random.Generator) -> dict[str, np.ndarray]:
    """``{bird}_{marker|keypoint}_{axis}`` columns from ``(F, N, K, len(axes))`` keypoints."""
    out: dict[str, np.ndarray] = {}
    for n, bird in enumerate(BIRDS):
        for marker in MARKERS:
            for a in axes:
                out[f"{bird}_{marker}_{a}"] = rng.normal(size=len(values))
        for k, name in enumerate(KEYPOINT_NAMES):
            for i, a in enumerate(axes):
                out[f"{bird}_{name}_{a}"] = values[:, n, k, i]
    return out


def write_dataset(root: Path, seq: SimSequence) -> Path:
    """Write the data set under ``root``; returns the sequence directory."""
    rng = np.random.default_rng(0)
    meta = pd.DataFrame(
        [[SEQUENCE, "training_01072022_12", "C0014", len(BIRDS), DATE, ";".join(BIRDS)]],
        columns=["Sequence", "ViconTrial", "SonyVideoName", "IndividualNum", "Date", "Subjects"],
    )
    meta.to_csv(root / "Pop3DMetadata.csv", index=False)
    seq_dir = root / f"Pigeon{len(BIRDS):02d}" / TRIAL
    calib = seq_dir / "CalibrationInfo"
    calib.mkdir(parents=True)
    for k, cam in enumerate(seq.rig, start=1):
        with (calib / f"{TRIAL}-Cam{k}-Intrinsics.p").open("wb") as fh:
            pickle.dump((cam.K, cam.dist[:5].reshape(1, 5)), fh)
        with (calib / f"{TRIAL}-Cam{k}-Extrinsics.p").open("wb") as fh:
            pickle.dump((cam.rvec.reshape(3, 1), 1000 * cam.t.reshape(3, 1)), fh)
    renderer = Renderer(seq.rig, len(BIRDS), seed=seq.scenario.seed)
    for split, span in SPLIT_FRAMES.items():
        folder = seq_dir / "TrainingSplit" / split
        folder.mkdir(parents=True)
        t = np.array(span)
        frames = np.arange(len(t))
        kp3 = _points(1000 * seq.poses3d[t], "xyz", rng)
        for k, _ in enumerate(seq.rig):
            stem = folder / f"{TRIAL}-Cam{k + 1}"
            _table(frames, kp3).to_csv(f"{stem}-Keypoint3D.csv")
            uv = seq.keypoints2d[t, k]
            _table(frames, _points(uv, "xy", rng)).to_csv(f"{stem}-Keypoint2D.csv")
            filtered = _points(uv + FILTER_SHIFT_PX, "xy", rng)
            _table(frames, filtered).to_csv(f"{stem}-Keypoint2DFiltered.csv")
            box = seq.boxes[t, k]
            xywh = np.concatenate([box[..., :2], box[..., 2:] - box[..., :2]], axis=-1)
            columns = {
                f"{bird}_BBox_{a}": xywh[:, n, i]
                for n, bird in enumerate(BIRDS)
                for i, a in enumerate("xywh")
            }
            _table(frames, columns).to_csv(f"{stem}-BBox.csv")
            video = cv2.VideoWriter(
                f"{stem}.mp4", cv2.VideoWriter_fourcc(*"mp4v"), 30, (WIDTH, HEIGHT)
            )
            for frame in t:
                video.write(renderer.render(seq, int(frame), k))
            video.release()
    return seq_dir
