"""`muppet3d import`: other labs' recordings (SLEAP/Anipose, DeepLabCut, DeepFly3D) as bags."""

from __future__ import annotations

import shutil
import time
from collections import defaultdict
from pathlib import Path

import cv2
import h5py
import numpy as np
import pandas as pd
import pytest
from mcap_ros2.reader import read_ros2_messages
from realdata import REALDATA

from muppet3d_ros.cli import main
from muppet3d_ros.core.calibration import load_calibration, save_calibration
from muppet3d_ros.core.keypoints import load_skeleton
from muppet3d_ros.io.deepfly3d import deepfly3d_session, read_deepfly3d
from muppet3d_ros.io.dlc import read_dlc
from muppet3d_ros.io.errors import InputError
from muppet3d_ros.io.session import load_session
from muppet3d_ros.io.session_bag import write_session_bag
from muppet3d_ros.offline.pipeline import PipelineConfig, bag_rig, run_on_bag
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate
from muppet3d_ros.sim.visibility import OUTSIDE, VISIBLE

MOUSE = REALDATA / "mouse-4cam"
FLY = REALDATA / "fly-7cam"
MOUSE_CAMERAS = ["back", "mid", "side", "top"]


def _stamp(msg) -> int:
    return msg.header.stamp.sec * 1_000_000_000 + msg.header.stamp.nanosec


def _by_topic(bag: Path) -> dict[str, list]:
    """Every message of the bag, decoded by mcap-ros2 (a decoder independent of ours)."""
    out = defaultdict(list)
    for m in read_ros2_messages(str(next(bag.glob("*.mcap")))):
        out[m.channel.topic].append(m)
    return out


@pytest.fixture(scope="module")
def mouse_bag(tmp_path_factory) -> tuple[Path, dict[str, list]]:
    bag = tmp_path_factory.mktemp("mouse") / "bag"
    write_session_bag(load_session(MOUSE), bag, images=False)
    return bag, _by_topic(bag)


def test_mouse_detections_keep_names_stamps_and_missing_points(mouse_bag) -> None:
    _, topics = mouse_bag
    skeleton = load_skeleton("mouse")
    assert {t for t in topics if "image" in t} == set()
    assert len(topics["/muppet3d/calibration"]) == len(topics["/tf_static"]) == 1
    stamps = [round(i * 1e9 / 30) for i in range(120)]
    for cam in MOUSE_CAMERAS:
        msgs = [m.ros_msg for m in topics[f"/{cam}/detections"]]
        assert len(msgs) == 120
        assert [_stamp(m) for m in msgs] == stamps  # one stamp per frame, in every camera
        assert [m.log_time_ns for m in topics[f"/{cam}/detections"]] == stamps
        assert all(list(m.keypoint_names) == list(skeleton.keypoints) for m in msgs)
        assert all(len(m.detections) == 1 for m in msgs)
        assert {m.camera_name for m in msgs} == {cam}
        kp = np.array([[(k.x, k.y, k.confidence) for k in m.detections[0].keypoints] for m in msgs])
        assert kp.shape == (120, 15, 3)
        # The analysis file of the same labels: identical points, NaN where it has NaN.
        analysis = MOUSE / cam / f"minimal_{cam}_proofread.analysis.h5"
        with h5py.File(analysis) as f:
            expected = np.transpose(f["tracks"][0], (2, 1, 0))  # (frames, nodes, xy)
            assert [n.decode() for n in f["node_names"]] == list(skeleton.keypoints)
        np.testing.assert_allclose(kp[..., :2], expected, rtol=1e-6, equal_nan=True)
        assert np.all(kp[np.isnan(kp[..., 0]), 2] == 0)
        assert np.all((kp[..., 2] >= 0) & (kp[..., 2] <= 1))
        boxes = np.array([(d.x1, d.y1, d.x2, d.y2) for m in msgs for d in m.detections])
        assert np.all(boxes[:, 0] <= np.nanmin(kp[..., 0], axis=1))
        assert np.all(boxes[:, 3] >= np.nanmax(kp[..., 1], axis=1))
    # SLEAP leaves points out in two cameras of this session: they stay missing.
    missing = {}
    for cam in MOUSE_CAMERAS:
        msgs = topics[f"/{cam}/detections"]
        missing[cam] = int(
            sum(np.isnan(k.x) for m in msgs for k in m.ros_msg.detections[0].keypoints)
        )
    assert missing == {"back": 392, "mid": 0, "side": 232, "top": 0}


def test_mouse_rig_reads_back_through_the_pipeline(mouse_bag) -> None:
    bag, topics = mouse_bag
    rig = bag_rig(bag)
    calibration = load_calibration(MOUSE / "calibration.toml")
    assert rig.names == MOUSE_CAMERAS
    for cam, ref in zip(rig, calibration, strict=True):
        np.testing.assert_allclose(cam.t, ref.t, rtol=1e-12)  # metres, from millimetres
        np.testing.assert_allclose(cam.K, ref.K)
    frames = {tf.child_frame_id for tf in topics["/tf_static"][0].ros_msg.transforms}
    assert frames == {f"{c}_optical_frame" for c in MOUSE_CAMERAS}


def test_mouse_bag_is_fused_near_anipose_points(mouse_bag) -> None:
    """The imported labels through the offline pipeline land where Anipose triangulated them."""
    bag, _ = mouse_bag
    result = run_on_bag(
        bag, source="detections", config=PipelineConfig(skeleton=load_skeleton("mouse"))
    )
    assert len(result.outputs) == 120 and not result.problems
    assert {tuple(o.ids.tolist()) for o in result.outputs} == {(1,)}  # one mouse, one identity
    fused = np.array([o.keypoints[0] for o in result.outputs])
    with h5py.File(MOUSE / "points3d.h5") as f:
        anipose = f["tracks"][:, 0] / 1000.0  # (frames, nodes, xyz), millimetres
    error = np.linalg.norm(fused - anipose, axis=-1)
    assert np.isfinite(error).all()
    assert np.median(error) < 0.008  # measured 4.2 mm


def test_mouse_import_with_images_of_a_few_frames(tmp_path: Path, capsys) -> None:
    bag = tmp_path / "bag"
    start = time.perf_counter()
    assert main(["import", str(MOUSE), "--out", str(bag), "--max-frames", "3"]) == 0
    print(f"mouse import of 3 frames with images: {time.perf_counter() - start:.2f} s")
    assert "skeleton 'mouse'" in capsys.readouterr().out
    topics = _by_topic(bag)
    for cam in MOUSE_CAMERAS:
        images = [m.ros_msg for m in topics[f"/{cam}/image_raw/compressed"]]
        dets = [m.ros_msg for m in topics[f"/{cam}/detections"]]
        assert len(images) == len(dets) == 3
        assert [_stamp(m) for m in images] == [_stamp(m) for m in dets]
        assert all(m.format == "jpeg" for m in images)
        image = cv2.imdecode(np.frombuffer(bytes(images[1].data), np.uint8), cv2.IMREAD_COLOR)
        assert image.shape == (1024, 1280, 3)
        assert images[0].header.frame_id == dets[0].header.frame_id == f"{cam}_optical_frame"
    assert main(["import", str(MOUSE), "--out", str(bag)]) == 2  # never overwrites


def test_a_skeleton_that_does_not_fit_is_an_error_naming_both_lists() -> None:
    with pytest.raises(InputError) as err:
        load_session(MOUSE, skeleton="pigeon")
    text = str(err.value)
    assert "minimal_back_proofread.slp" in text
    assert "'Nose', 'Ear_R'" in text and "'hd_beak', 'hd_nose'" in text
    assert "--skeleton" in text


def _dlc_table(points: np.ndarray, likelihood: np.ndarray, bodyparts, individuals=None):
    """A DataFrame in DeepLabCut's layout: frames x (scorer, [individuals,] bodyparts, coords)."""
    scorer = "DLC_resnet50_testJan1shuffle1_1000"
    F, _, K, _ = points.shape
    values = np.concatenate([points, likelihood[..., None]], axis=-1).reshape(F, -1)
    if individuals is None:
        columns = pd.MultiIndex.from_product(
            [[scorer], bodyparts, ["x", "y", "likelihood"]], names=["scorer", "bodyparts", "coords"]
        )
        values = values[:, : K * 3]
    else:
        columns = pd.MultiIndex.from_product(
            [[scorer], individuals, bodyparts, ["x", "y", "likelihood"]],
            names=["scorer", "individuals", "bodyparts", "coords"],
        )
    return pd.DataFrame(values, columns=columns)


def test_dlc_csv_and_h5_read_alike(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    parts = ["snout", "leftear", "rightear", "tailbase"]
    points = rng.uniform(0, 640, (6, 2, 4, 2))
    points[2, 1, 3] = np.nan  # DLC writes NaN for a point it did not place
    likelihood = rng.uniform(0, 1, (6, 2, 4))
    table = _dlc_table(points, likelihood, parts, ["mouse1", "mouse2"])
    table.to_csv(tmp_path / "multi.csv")
    table.to_hdf(tmp_path / "multi.h5", key="df_with_missing", format="table", mode="w")
    assert (tmp_path / "multi.csv").read_text().splitlines()[1].startswith("individuals,mouse1")
    for name in ("multi.csv", "multi.h5"):
        pred = read_dlc(tmp_path / name)
        assert pred.keypoint_names == tuple(parts)
        np.testing.assert_array_equal(pred.frames, np.arange(6))
        np.testing.assert_allclose(pred.points, points, equal_nan=True)
        expected = np.where(np.isnan(points[..., 0]), 0.0, likelihood)
        np.testing.assert_allclose(pred.confidence, expected)
    single = _dlc_table(points[:, :1], likelihood[:, :1], parts)
    single.to_csv(tmp_path / "single.csv")
    pred = read_dlc(tmp_path / "single.csv")
    np.testing.assert_allclose(pred.points, points[:, :1], equal_nan=True)


def test_names_of_no_shipped_skeleton_ask_for_a_skeleton_file(tmp_path: Path) -> None:
    points = np.full((3, 1, 2, 2), 10.0)
    table = _dlc_table(points, np.ones((3, 1, 2)), ["snout", "tailbase"])
    shutil.copy(MOUSE / "calibration.toml", tmp_path / "calibration.toml")
    for cam in MOUSE_CAMERAS:
        (tmp_path / cam).mkdir()
        table.to_csv(tmp_path / cam / f"{cam}DLC.csv")
    with pytest.raises(InputError) as err:
        load_session(tmp_path, fps=30)
    assert "['snout', 'tailbase'] are not those of any shipped skeleton" in str(err.value)
    assert "--skeleton FILE" in str(err.value)
    with pytest.raises(InputError, match="no video gives a frame rate"):
        load_session(tmp_path, skeleton="mouse")


@pytest.fixture(scope="module")
def sim_dlc_session(tmp_path_factory) -> tuple[Path, object]:
    """A simulated pigeon loft as a DeepLabCut session: calibration.toml, one CSV per camera."""
    seq = generate(Scenario(n_animals=2, duration_s=1.0, width=640, height=360, seed=11))
    root = tmp_path_factory.mktemp("dlc_session")
    save_calibration(seq.rig, root / "calibration.toml")
    names = list(load_skeleton("pigeon").keypoints)
    for c, cam in enumerate(seq.rig):
        vis = seq.visibility[:, c]
        points = np.where((vis != OUTSIDE)[..., None], seq.keypoints2d[:, c], np.nan)
        likelihood = np.where(vis == VISIBLE, 0.95, 0.3)
        (root / cam.name).mkdir()
        table = _dlc_table(points, likelihood, names, [f"bird{i}" for i in seq.ids])
        table.to_csv(root / cam.name / f"{cam.name}DLC_resnet50.csv")
    return root, seq


def test_dlc_session_bag_is_fused_by_the_offline_pipeline(sim_dlc_session, tmp_path) -> None:
    root, seq = sim_dlc_session
    session = load_session(root, fps=30)
    assert session.skeleton.name == "pigeon" and session.rig.names == seq.rig.names
    write_session_bag(session, tmp_path / "bag")
    result = run_on_bag(tmp_path / "bag", source="detections")
    assert len(result.outputs) == seq.n_frames
    last = result.outputs[-1]
    assert len(last.ids) == 2
    # Each fused animal lies on one simulated bird (keypoints exact, so to well under a cm).
    err = np.linalg.norm(last.keypoints[:, None] - seq.poses3d[-1][None], axis=-1)
    assert np.nanmedian(err, axis=2).min(axis=1).max() < 0.01


def test_fly_rig_reprojects_deepfly3d_points_within_a_few_pixels() -> None:
    result = read_deepfly3d(FLY, load_skeleton("fly").keypoints)
    assert result.rig.names == [f"camera_{c}" for c in range(7)]
    assert result.points3d.shape == (15, 38, 3)
    centre = np.nanmean(result.points3d, axis=(0, 1))
    distances = [np.linalg.norm(cam.center - centre) for cam in result.rig]
    assert min(distances) > 0.10 and max(distances) < 0.13  # metres: about 117 mm
    errors = {}
    for cam in result.rig:
        observed = result.predictions[cam.name].points[:, 0]
        e = np.linalg.norm(cam.project(result.points3d) - observed, axis=-1)
        errors[cam.name] = e[np.isfinite(e)]
    print(
        {
            n: f"median {np.median(e):.2f} px, p95 {np.percentile(e, 95):.2f} px"
            for n, e in errors.items()
            if e.size
        }
    )
    assert errors["camera_3"].size == 0  # the front camera has no 2D points
    for name, e in errors.items():
        if name != "camera_3":
            assert e.size >= 200, name
            assert np.median(e) < 5 and np.percentile(e, 95) < 10, name


def test_fly_skeleton_sides_match_the_data() -> None:
    """fly.yaml's L_* points lie on the fly's left, and its flip pairs mirror each other."""
    skeleton = load_skeleton("fly")
    p = np.nanmean(read_deepfly3d(FLY, skeleton.keypoints).points3d, axis=0)
    i = skeleton.index

    def mean(names: list[str]) -> np.ndarray:
        return p[[i[n] for n in names]].mean(axis=0)

    legs = ["LF", "LM", "LH", "RF", "RM", "RH"]
    forward = mean(["LF_body_coxa", "RF_body_coxa"]) - mean(["LH_body_coxa", "RH_body_coxa"])
    forward /= np.linalg.norm(forward)
    down = mean([f"{s}_tarsus_tip" for s in legs]) - mean([f"{s}_body_coxa" for s in legs])
    up = -(down - down @ forward * forward)
    up /= np.linalg.norm(up)
    left = np.cross(up, forward)  # x forward, z up: y is left (the rig's R are rotations)
    for a, b in skeleton.flip_pairs:
        assert skeleton.keypoints[a][0] == "L" and skeleton.keypoints[b][0] == "R"
    centre = mean([f"{s}_body_coxa" for s in legs])
    for leg in ("F", "M", "H"):
        assert (p[i[f"L{leg}_body_coxa"]] - centre) @ left > 1e-4  # 0.1 mm off the midplane
        assert (p[i[f"R{leg}_body_coxa"]] - centre) @ left < -1e-4
    # Mirrored across the midplane, each left body-coxa lands near its right partner.
    for leg in ("F", "M", "H"):
        lc = p[i[f"L{leg}_body_coxa"]] - centre
        rc = p[i[f"R{leg}_body_coxa"]] - centre
        mirrored = lc - 2 * (lc @ left) * left
        assert np.linalg.norm(mirrored - rc) < 0.15 * np.linalg.norm(lc - rc) + 1e-4


def test_fly_bag_passes_jpeg_files_on_unchanged(tmp_path: Path) -> None:
    start = time.perf_counter()
    session = deepfly3d_session(FLY, fps=100)
    write_session_bag(session, tmp_path / "bag")
    print(f"fly import with images: {time.perf_counter() - start:.2f} s")
    topics = _by_topic(tmp_path / "bag")
    skeleton = load_skeleton("fly")
    for c in range(7):
        cam = f"camera_{c}"
        dets = [m.ros_msg for m in topics[f"/{cam}/detections"]]
        images = [m.ros_msg for m in topics[f"/{cam}/image_raw/compressed"]]
        assert len(dets) == len(images) == 15
        assert [_stamp(m) for m in dets] == [f * 10_000_000 for f in range(15)]
        assert all(list(m.keypoint_names) == list(skeleton.keypoints) for m in dets)
        assert all(len(d.keypoints) == 38 for m in dets for d in m.detections)
        raw = (FLY / "reference" / f"camera_{c}_img_4.jpg").read_bytes()
        assert bytes(images[4].data) == raw
    assert len(topics["/muppet3d/calibration"][0].ros_msg.cameras) == 7
    assert sum(len(m.ros_msg.detections) for m in topics["/camera_3/detections"]) == 0


def test_video_of_another_size_than_calibrated_is_an_error(tmp_path: Path) -> None:
    session = tmp_path / "session"
    session.mkdir()
    rig = load_calibration(MOUSE / "calibration.toml")
    for cam in rig:
        (session / cam.name).symlink_to(MOUSE / cam.name)
        cam.width, cam.height = 640, 512
    save_calibration(rig, session / "calibration.toml")
    with pytest.raises(InputError, match="1280x1024 but the calibration says 640x512"):
        load_session(session)


def test_a_video_rate_no_camera_has_asks_for_fps() -> None:
    from muppet3d_ros.io.session import frame_rate

    with pytest.raises(InputError, match="pass the recording's rate with --fps"):
        frame_rate(None, {"camera_0.mp4": 0.2}, "df3d_result.pkl")
    assert frame_rate(100.0, {"camera_0.mp4": 0.2}, "df3d_result.pkl") == (100.0, "--fps")
