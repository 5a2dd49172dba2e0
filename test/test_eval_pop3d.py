"""3D-POP reader on a small sequence written in the data set's own format."""

from __future__ import annotations

import csv
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest

from muppet3d_ros.core.camera import Camera
from muppet3d_ros.core.keypoints import KEYPOINT_NAMES, TAIL
from muppet3d_ros.eval.pop3d import Pop3DError, load_sequence, read_metadata, sequence_dir

BIRDS = ["452_0107", "484_0107"]
SEQ = "Sequence7_n02_01072022"
FRAMES = np.arange(0, 5)
WIDTH, HEIGHT = 640, 480


def _cameras() -> list[Camera]:
    cams = []
    for k, yaw in enumerate((0.0, 0.5, -0.5), start=1):
        rvec = np.array([0.0, yaw, 0.0])
        R = cv2.Rodrigues(rvec)[0]
        centre = np.array([-3.0 * np.sin(yaw), 0.0, -3.0 * np.cos(yaw)])
        K = np.array([[500.0, 0, 320], [0, 500, 240], [0, 0, 1]])
        dist = np.array([0.01, -0.002, 0.0, 0.0, 0.0])
        cams.append(Camera(f"cam{k}", WIDTH, HEIGHT, K, dist, R, -R @ centre))
    return cams


def _truth() -> np.ndarray:
    """(F, N, K, 3) metres; bird 1's tail missing in frame 2."""
    rng = np.random.default_rng(3)
    base = rng.uniform(-0.05, 0.05, size=(len(BIRDS), len(KEYPOINT_NAMES), 3))
    base[1] += [0.3, 0.0, 0.0]
    kp = base[None] + (0.01 * FRAMES)[:, None, None, None]
    kp[2, 1, TAIL] = np.nan
    return kp


def _write_csv(path: Path, header: list[str], rows: np.ndarray) -> None:
    with path.open("w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(header)
        for r in rows:
            w.writerow(["" if not np.isfinite(v) else f"{v:.6f}" for v in r])


def write_fixture(root: Path) -> Path:
    seq = root / "Pigeon02" / SEQ
    for d in ("Annotation", "CalibrationInfo", "Videos"):
        (seq / d).mkdir(parents=True)
    with (root / "Pop3DMetadata.csv").open("w", newline="") as fh:
        fh.write("Sequence,ViconTrial,SonyVideoName,IndividualNum,Date,Subjects\n")
        fh.write(f"7,training_01072022_08,C0009,2,01072022,{';'.join(BIRDS)}\n")
    truth = _truth()
    frames = FRAMES[:, None].astype(float)
    # Columns in file order: a different keypoint order than ours, to test reordering.
    kp_file_order = list(reversed(KEYPOINT_NAMES))
    for k, cam in enumerate(_cameras(), start=1):
        with (seq / "CalibrationInfo" / f"{SEQ}-Cam{k}-Intrinsics.p").open("wb") as fh:
            pickle.dump((cam.K, cam.dist[:5].reshape(1, 5)), fh)
        with (seq / "CalibrationInfo" / f"{SEQ}-Cam{k}-Extrinsics.p").open("wb") as fh:
            pickle.dump((cam.rvec.reshape(3, 1), (cam.t * 1000).reshape(3, 1)), fh)
        h3 = ["frame"] + [f"{b}_{kp}_{a}" for b in BIRDS for kp in kp_file_order for a in "xyz"]
        order = [KEYPOINT_NAMES.index(n) for n in kp_file_order]
        _write_csv(
            seq / "Annotation" / f"{SEQ}-Cam{k}-Keypoint3D.csv",
            h3,
            np.hstack([frames, (truth[:, :, order] * 1000).reshape(len(FRAMES), -1)]),
        )
        uv = cam.project(truth)
        h2 = ["frame"] + [f"{b}_{kp}_{a}" for b in BIRDS for kp in kp_file_order for a in "xy"]
        for kind in ("Keypoint2D", "Keypoint2DFiltered"):
            _write_csv(
                seq / "Annotation" / f"{SEQ}-Cam{k}-{kind}.csv",
                h2,
                np.hstack([frames, uv[:, :, order].reshape(len(FRAMES), -1)]),
            )
        lo, hi = np.nanmin(uv, axis=2), np.nanmax(uv, axis=2)
        xywh = np.concatenate([lo, hi - lo], axis=-1)
        hb = ["frame"] + [f"{b}_BBox_{a}" for b in BIRDS for a in "xywh"]
        _write_csv(
            seq / "Annotation" / f"{SEQ}-Cam{k}-BBox.csv",
            hb,
            np.hstack([frames, xywh.reshape(len(FRAMES), -1)]),
        )
        video = cv2.VideoWriter(
            str(seq / "Videos" / f"{SEQ}-Cam{k}.mp4"), cv2.VideoWriter_fourcc(*"mp4v"), 30, (64, 48)
        )
        for f in FRAMES:
            video.write(np.full((48, 64, 3), 40 * f, dtype=np.uint8))
        video.release()
    return seq


@pytest.fixture(scope="module")
def fixture_root(tmp_path_factory) -> Path:
    root = tmp_path_factory.mktemp("pop3d")
    write_fixture(root)
    return root


def test_metadata_and_sequence_lookup(fixture_root):
    rows = read_metadata(fixture_root)
    assert rows[0]["Subjects"] == BIRDS
    assert sequence_dir(fixture_root, 7) == fixture_root / "Pigeon02" / SEQ
    with pytest.raises(Pop3DError, match="sequence 8"):
        sequence_dir(fixture_root, 8)


def test_sequence_arrays_in_canonical_order_and_metres(fixture_root):
    seq = load_sequence(sequence_dir(fixture_root, 7))
    truth = _truth()
    assert seq.subjects == BIRDS and seq.cameras == ["cam1", "cam2", "cam3"]
    assert seq.num_individuals == 2 and seq.trial == SEQ
    np.testing.assert_array_equal(seq.frames, FRAMES)
    np.testing.assert_allclose(seq.keypoints3d, truth, atol=1e-9, equal_nan=True)
    assert np.isnan(seq.keypoints3d[2, 1, TAIL]).all()
    assert seq.keypoints2d.shape == (3, len(FRAMES), 2, len(KEYPOINT_NAMES), 2)
    assert np.isnan(seq.keypoints2d[:, 2, 1, TAIL]).all()
    np.testing.assert_allclose(seq.rig["cam2"].t, _cameras()[1].t, atol=1e-9)
    # The 3D ground truth reprojects onto the 2D ground truth: same frame, same units.
    assert (seq.reprojection_error() < 1e-3).all()
    x1, y1, x2, y2 = np.moveaxis(seq.boxes, -1, 0)
    assert (x2 > x1).all() and (y2 > y1).all()
    assert np.nanmax(seq.keypoints2d[..., 0]) <= np.nanmax(x2) + 1e-3


def test_video_is_read_lazily_from_a_start_frame(fixture_root):
    seq = load_sequence(sequence_dir(fixture_root, 7))
    frames = list(seq.iter_video("cam1", start=2))
    assert [i for i, _ in frames] == [2, 3, 4]
    assert frames[0][1].shape == (48, 64, 3)
    assert abs(float(frames[1][1].mean()) - 120) < 10


def test_missing_and_malformed_files_say_which(tmp_path):
    seq = write_fixture(tmp_path)
    (seq / "Annotation" / f"{SEQ}-Cam2-BBox.csv").unlink()
    with pytest.raises(Pop3DError, match=r"Cam2-BBox\.csv does not exist"):
        load_sequence(seq)
    bad = seq / "Annotation" / f"{SEQ}-Cam1-Keypoint2D.csv"
    text = bad.read_text().splitlines()
    text[2] = text[2].replace(text[2].split(",")[1], "oops", 1)
    bad.write_text("\n".join(text) + "\n")
    with pytest.raises(Pop3DError, match=r"Cam1-Keypoint2D.csv:3"):
        load_sequence(seq, filtered_2d=False)
