"""Calibration loading, saving and validation."""

from __future__ import annotations

import logging
import pickle
from pathlib import Path

import cv2
import numpy as np
import pytest
import yaml

from muppet3d_ros.core.calibration import (
    CalibrationError,
    load_calibration,
    rig_from_camera_infos,
    save_calibration,
)
from muppet3d_ros.core.camera import Camera, Rig

EXAMPLE = Path(__file__).resolve().parents[1] / "config" / "calibration_example.yaml"


def _random_rig(seed: int = 0, n: int = 3) -> Rig:
    rng = np.random.default_rng(seed)
    cams = []
    for i in range(n):
        K = [[1000 + rng.random() * 500, 0, 640 + rng.random()], [0, 1100, 360.25], [0, 0, 1]]
        dist = rng.normal(scale=0.05, size=8 if i == 2 else 5)
        R = cv2.Rodrigues(rng.normal(size=3))[0]
        cams.append(Camera(f"c{i}", 1280, 720, K, dist, R, rng.normal(size=3), f"f{i}"))
    return Rig(cams, "arena")


def _assert_same_rig(a: Rig, b: Rig, tol: float) -> None:
    assert a.names == b.names
    assert a.world_frame == b.world_frame
    for ca, cb in zip(a, b, strict=True):
        assert (ca.width, ca.height) == (cb.width, cb.height)
        for field in ("K", "dist", "R", "t"):
            np.testing.assert_allclose(getattr(ca, field), getattr(cb, field), rtol=0, atol=tol)


def test_example_file_loads_and_cameras_see_arena_centre() -> None:
    rig = load_calibration(EXAMPLE)
    assert rig.names == ["cam0", "cam1", "cam2", "cam3"]
    assert rig[1].frame_id == "cam1_optical_frame"
    uv = rig.project(np.array([0.0, 0.0, 0.3]))
    np.testing.assert_allclose(uv, np.tile([960.0, 540.0], (4, 1)), atol=0.05)
    np.testing.assert_allclose(rig[0].center, [1.7678, 1.7678, 2.0], atol=1e-3)


def test_yaml_round_trip_exact(tmp_path: Path) -> None:
    rig = _random_rig()
    save_calibration(rig, tmp_path / "rig.yaml")
    back = load_calibration(tmp_path / "rig.yaml")
    _assert_same_rig(rig, back, 1e-12)
    assert [c.frame_id for c in back] == ["f0", "f1", "f2"]


def test_toml_round_trip_exact_and_in_millimetres(tmp_path: Path) -> None:
    rig = _random_rig(1)
    path = tmp_path / "calibration.toml"
    save_calibration(rig, path)
    back = load_calibration(path)
    # The name is kept, the frame id falls back to the default (Anipose has no field).
    _assert_same_rig(Rig(list(rig), "world"), back, 1e-12)
    import tomllib

    doc = tomllib.loads(path.read_text())
    np.testing.assert_allclose(doc["cam_0"]["translation"], rig[0].t * 1000, rtol=1e-15)
    assert doc["metadata"]["unit_scale"] == 0.001


def test_anipose_file_without_metadata_defaults_to_mm(tmp_path: Path, caplog) -> None:
    path = tmp_path / "calibration.toml"
    path.write_text(
        '[cam_0]\nname = "A"\nsize = [ 1920, 1080 ]\n'
        "matrix = [ [ 1500.0, 0.0, 960.0 ], [ 0.0, 1500.0, 540.0 ], [ 0.0, 0.0, 1.0 ] ]\n"
        "distortions = [ -0.1, 0.01, 0.0, 0.0, 0.0 ]\nrotation = [ 0.1, 0.2, 0.3 ]\n"
        "translation = [ 100.0, -250.0, 3000.0 ]\nfisheye = false\n\n"
        '[cam_1]\nname = "B"\nsize = [ 1920, 1080 ]\n'
        "matrix = [ [ 1500.0, 0.0, 960.0 ], [ 0.0, 1500.0, 540.0 ], [ 0.0, 0.0, 1.0 ] ]\n"
        "distortions = [ 0.0, 0.0, 0.0, 0.0, 0.0 ]\nrotation = [ 0.0, 0.0, 0.0 ]\n"
        "translation = [ 0.0, 0.0, 2000.0 ]\n\n[metadata]\nadjusted = false\n"
    )
    with caplog.at_level(logging.INFO):
        rig = load_calibration(path)
    assert "millimetres" in caplog.text
    assert rig.names == ["A", "B"]
    np.testing.assert_allclose(rig["A"].t, [0.1, -0.25, 3.0], rtol=1e-15)
    np.testing.assert_allclose(rig["A"].R, cv2.Rodrigues(np.array([0.1, 0.2, 0.3]))[0])
    np.testing.assert_allclose(load_calibration(path, unit_scale=0.01)["B"].t, [0, 0, 20.0])


def test_pop3d_pickles_in_mm_load_to_metres(tmp_path: Path) -> None:
    info = tmp_path / "seq07" / "CalibrationInfo"
    info.mkdir(parents=True)
    rng = np.random.default_rng(3)
    truth = {}
    for k in (1, 2, 3, 4):
        K = np.array([[2600.0 + k, 0, 1920.5], [0, 2601.0, 1080.25], [0, 0, 1]])
        dist = rng.normal(scale=0.01, size=(1, 5))
        rvec = rng.normal(size=(3, 1))
        tvec_mm = rng.normal(scale=2000, size=(3, 1))
        truth[f"cam{k}"] = (K, dist, rvec, tvec_mm)
        with (info / f"Trial_12-Cam{k}-Intrinsics.p").open("wb") as f:
            pickle.dump((K, dist), f)
        with (info / f"Trial_12-Cam{k}-Extrinsics.p").open("wb") as f:
            pickle.dump((rvec, tvec_mm), f)
    rig = load_calibration(tmp_path / "seq07")
    assert rig.names == ["cam1", "cam2", "cam3", "cam4"]
    for name, (K, dist, rvec, tvec_mm) in truth.items():
        cam = rig[name]
        assert (cam.width, cam.height) == (3840, 2160)
        np.testing.assert_array_equal(cam.K, K)
        np.testing.assert_array_equal(cam.dist[:5], dist.ravel())
        np.testing.assert_allclose(cam.t, tvec_mm.ravel() / 1000, rtol=1e-15)
        np.testing.assert_allclose(cam.R, cv2.Rodrigues(rvec)[0], atol=1e-15)
    # The same folder reached directly, with another image size.
    assert load_calibration(info, image_size=(1920, 1080))["cam2"].width == 1920


def test_pop3d_refuses_pickles_that_run_code(tmp_path: Path) -> None:
    class Evil:
        def __reduce__(self):
            return (print, ("pwned",))

    with (tmp_path / "T-Cam1-Intrinsics.p").open("wb") as f:
        pickle.dump(Evil(), f)
    (tmp_path / "T-Cam1-Extrinsics.p").write_bytes(pickle.dumps((np.zeros(3), np.zeros(3))))
    with pytest.raises(CalibrationError, match=r"cam1.*refusing to load builtins\.print"):
        load_calibration(tmp_path)


def _yaml_with(tmp_path: Path, **changes) -> Path:
    doc = yaml.safe_load(EXAMPLE.read_text())
    cam = doc["cameras"][2]
    for key, value in changes.items():
        if value is None:
            del cam[key]
        else:
            cam[key] = value
    path = tmp_path / "bad.yaml"
    path.write_text(yaml.safe_dump(doc))
    return path


R_BAD = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.001]]
R_MIRROR = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]]


@pytest.mark.parametrize(
    ("changes", "field", "hint"),
    [
        ({"K": [[1400, 0, 960], [0, float("nan"), 540], [0, 0, 1]]}, "K", "finite"),
        ({"K": [[1400, 0, 960], [5, 1400, 540], [0, 0, 1]]}, "K", "upper triangular"),
        ({"K": [[1400, 2, 960], [0, 1400, 540], [0, 0, 1]]}, "K", "skew"),
        ({"K": [[-1400, 0, 960], [0, 1400, 540], [0, 0, 1]]}, "K", "positive"),
        ({"K": [[1400, 0, 960], [0, 1400, 540]]}, "K", "shape"),
        ({"dist": [0.1, 0.2, 0.3]}, "dist", "4, 5 or 8"),
        ({"rvec": None, "R": R_BAD}, "R", "not a rotation"),
        ({"rvec": None, "R": R_MIRROR}, "R", "determinant"),
        ({"rvec": None}, "R", "exactly one"),
        ({"R": R_MIRROR}, "R", "exactly one"),
        ({"rvec": [0.1, float("inf"), 0.0]}, "rvec", "finite"),
        ({"t": [1.0, 2.0]}, "t", "shape"),
        ({"t": None}, "t", "missing"),
        ({"width": -5}, "width", "positive"),
        ({"height": "tall"}, "height", "positive"),
        ({"name": "cam0"}, "name", "duplicate"),
    ],
)
def test_validation_errors_name_file_camera_and_field(tmp_path, changes, field, hint) -> None:
    path = _yaml_with(tmp_path, **changes)
    with pytest.raises(CalibrationError) as info:
        load_calibration(path)
    msg = str(info.value)
    assert str(path) in msg
    expected_cam = changes.get("name", "cam2")
    assert f"camera {expected_cam!r}" in msg
    assert f"field {field!r}" in msg
    assert hint in msg


def test_missing_unknown_and_malformed_files(tmp_path: Path) -> None:
    with pytest.raises(CalibrationError, match="does not exist"):
        load_calibration(tmp_path / "nope.yaml")
    (tmp_path / "rig.json").write_text("{}")
    with pytest.raises(CalibrationError, match="unknown calibration format"):
        load_calibration(tmp_path / "rig.json")
    (tmp_path / "rig.yaml").write_text("world_frame: w\n")
    with pytest.raises(CalibrationError, match="field 'cameras': is missing"):
        load_calibration(tmp_path / "rig.yaml")
    (tmp_path / "rig.toml").write_text("[cam_0\n")
    with pytest.raises(CalibrationError, match="not valid TOML"):
        load_calibration(tmp_path / "rig.toml")
    with pytest.raises(CalibrationError, match=r"no '\{Trial\}-Cam\{k\}-Intrinsics\.p' files"):
        load_calibration(tmp_path)
    assert issubclass(CalibrationError, ValueError)


def test_rig_from_camera_infos_matches_loaded_rig() -> None:
    rig = load_calibration(EXAMPLE)

    class Header:
        frame_id = "custom_frame"

    class Info:  # the fields of sensor_msgs/CameraInfo that matter
        def __init__(self, cam: Camera) -> None:
            self.header = Header()
            self.k = cam.K.ravel()
            self.d = list(cam.dist[:5])
            self.width, self.height = cam.width, cam.height

    built = rig_from_camera_infos({c.name: Info(c) for c in rig}, rig)
    _assert_same_rig(rig, built, 0.0)
    assert built[0].frame_id == "custom_frame"
    # CameraCalibration-like items carry their own extrinsics.
    msgs = [
        {"name": c.name, "frame_id": c.frame_id, "k": c.K.ravel(), "d": c.dist, "r": c.R.ravel(),
         "t": c.t, "width": c.width, "height": c.height}
        for c in rig
    ]  # fmt: skip
    _assert_same_rig(rig, rig_from_camera_infos(msgs), 0.0)
    with pytest.raises(CalibrationError, match=r"camera 'cam9'.*field 'extrinsics'"):
        rig_from_camera_infos({"cam9": Info(rig[0])}, rig)
