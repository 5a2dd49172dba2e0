"""Calibration files a ROS lab has: camera_calibration_parsers YAML and OpenCV FileStorage."""

from __future__ import annotations

import cv2
import numpy as np
import pytest
import yaml

from muppet3d_ros.core.calibration import (
    CalibrationError,
    load_calibration,
    load_partial_calibration,
    make_camera,
)
from muppet3d_ros.core.calibration_formats import read_camera_info_yaml

# camera_calibration_parsers' documented example (its README / the ROS wiki's
# camera_calibration_parsers page), as cameracalibrator writes it.
CAMERA_INFO_YAML = """\
image_width: 640
image_height: 480
camera_name: narrow_stereo
camera_matrix:
  rows: 3
  cols: 3
  data: [414.2, 0, 323.6, 0, 413.9, 231.4, 0, 0, 1]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.2958, 0.0825, 0.0016, -0.0008, 0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1, 0, 0, 0, 1, 0, 0, 0, 1]
projection_matrix:
  rows: 3
  cols: 4
  data: [357.5, 0, 323.1, 0, 0, 381.1, 230.2, 0, 0, 0, 1, 0]
"""
K_EXAMPLE = [[414.2, 0, 323.6], [0, 413.9, 231.4], [0, 0, 1]]
D_EXAMPLE = [-0.2958, 0.0825, 0.0016, -0.0008, 0]


def _camera(name, rvec, t, f=800.0):
    return make_camera(
        "test",
        name=name,
        width=1280,
        height=720,
        K=[[f, 0, 641.5], [0, f * 1.01, 359.25], [0, 0, 1]],
        dist=[-0.12, 0.03, 0.001, -0.002, 0.004],
        rvec=rvec,
        t=t,
    )


CAM_A = _camera("camA", [0.1, -0.2, 0.05], [0.3, -0.1, 2.5])
CAM_B = _camera("camB", [-0.3, 0.4, 0.1], [-0.6, 0.2, 2.2], f=900.0)


def _same(got, want, t_scale=1.0):
    assert (got.width, got.height) == (want.width, want.height)
    np.testing.assert_allclose(got.K, want.K, rtol=1e-12)
    np.testing.assert_allclose(got.dist, want.dist, rtol=1e-12)
    np.testing.assert_allclose(got.R, want.R, atol=1e-12)
    np.testing.assert_allclose(got.t, want.t * t_scale, atol=1e-12)


def _write_fields(fs, cam, suffix="", rodrigues=False):
    fs.write("K" + suffix, cam.K)
    fs.write("D" + suffix, cam.dist[:5].reshape(1, 5))
    fs.write("R" + suffix, cam.rvec.reshape(3, 1) if rodrigues else cam.R)
    fs.write("T" + suffix, cam.t.reshape(3, 1))
    fs.write("image_width" + suffix, cam.width)
    fs.write("image_height" + suffix, cam.height)


@pytest.mark.parametrize("suffix", [".yaml", ".xml"])
def test_one_camera_written_by_cv2_filestorage_comes_back(tmp_path, suffix):
    path = tmp_path / f"calib{suffix}"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    _write_fields(fs, CAM_A, rodrigues=True)
    fs.write("camera_name", "camA")
    fs.release()
    if suffix == ".yaml":
        assert path.read_text().startswith("%YAML:1.0")
        with pytest.raises(yaml.YAMLError):
            yaml.safe_load(path.read_text())
    rig = load_calibration(path)
    assert rig.names == ["camA"]
    _same(rig["camA"], CAM_A)


def test_per_camera_mappings_in_millimetres(tmp_path):
    path = tmp_path / "rig.yml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for cam in (CAM_A, CAM_B):
        fs.startWriteStruct(cam.name, cv2.FileNode_MAP)
        fs.write("camera_matrix", cam.K)
        fs.write("distortion_coefficients", cam.dist[:5])
        fs.write("R", cam.R)
        fs.write("t", cam.t * 1000)
        fs.write("image_width", cam.width)
        fs.write("image_height", cam.height)
        fs.endWriteStruct()
    fs.release()
    rig = load_calibration(path, unit_scale=0.001)
    assert rig.names == ["camA", "camB"]
    _same(rig["camA"], CAM_A)
    _same(rig["camB"], CAM_B)
    # The partial loader hands OpenCV files to the same reader: complete, no poses.
    partial = load_partial_calibration(path, unit_scale=0.001)
    assert partial.poses == {} and partial.names == ["camA", "camB"]


def test_stereo_calibrate_layout_puts_the_first_camera_at_the_origin(tmp_path):
    # stereoCalibrate's R, T take camera 1's frame to camera 2's.
    first = _camera("cam1", [0, 0, 0], [0, 0, 0])
    second = _camera("cam2", [0.02, -0.3, 0.01], [-0.12, 0.004, 0.01], f=810.0)
    path = tmp_path / "stereo.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    for n, cam in (("1", first), ("2", second)):
        fs.write("K" + n, cam.K)
        fs.write("D" + n, cam.dist[:5])
    fs.write("R", second.R)
    fs.write("T", second.t)
    fs.write("R1", np.eye(3))  # stereoRectify's rectifying rotation, not a pose
    fs.release()
    rig = load_calibration(path)
    assert rig.names == ["cam1", "cam2"]
    _same(rig["cam1"], first)
    _same(rig["cam2"], second)


def test_numbered_cameras_with_their_own_poses(tmp_path):
    path = tmp_path / "multi.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    for n, cam in (("_0", CAM_A), ("_1", CAM_B), ("_2", CAM_A)):
        _write_fields(fs, cam, n)
    fs.release()
    rig = load_calibration(path)
    assert rig.names == ["cam0", "cam1", "cam2"]
    _same(rig["cam1"], CAM_B)


def test_opencv_errors_name_file_camera_and_field(tmp_path):
    path = tmp_path / "nosize.yaml"
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("K", CAM_A.K)
    fs.write("R", CAM_A.R)
    fs.write("T", CAM_A.t)
    fs.release()
    with pytest.raises(CalibrationError, match=r"nosize\.yaml: camera 'nosize': field 'image_"):
        load_calibration(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("K", CAM_A.K)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    fs.release()
    with pytest.raises(CalibrationError, match=r"field 'R/T': are missing"):
        load_calibration(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("K", np.array([[800.0, 0, 640], [0, 800, 360], [0, 0, 2]]))
    fs.write("R", CAM_A.R)
    fs.write("T", CAM_A.t)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    fs.release()
    with pytest.raises(CalibrationError, match=r"camera 'nosize': field 'K': is not upper"):
        load_calibration(path)
    fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    fs.write("focal", 800.0)
    fs.release()
    with pytest.raises(CalibrationError, match=r"no camera found \(top-level keys \['focal'\]"):
        load_calibration(path)


def test_camera_info_yaml_gives_camera_info_fields(tmp_path):
    path = tmp_path / "narrow.yaml"
    path.write_text(CAMERA_INFO_YAML)
    info = read_camera_info_yaml(path)
    assert (info["name"], info["width"], info["height"]) == ("narrow_stereo", 640, 480)
    assert info["k"] == [v for row in K_EXAMPLE for v in row]
    assert info["d"] == D_EXAMPLE and len(info["p"]) == 12 and len(info["r"]) == 9
    # Given alone, it is no rig: the error says how to use it.
    with pytest.raises(CalibrationError, match=r"camera 'narrow_stereo'.*intrinsics: narrow\.yaml"):
        load_calibration(path)


def test_rig_entry_takes_intrinsics_from_a_camera_info_file(tmp_path):
    (tmp_path / "intrinsics").mkdir()
    (tmp_path / "intrinsics" / "cam0.yaml").write_text(CAMERA_INFO_YAML)
    rig_file = tmp_path / "rig.yaml"
    entry = {"name": "cam0", "intrinsics": "intrinsics/cam0.yaml"}
    entry |= {"rvec": CAM_A.rvec.tolist(), "t": CAM_A.t.tolist(), "frame_id": "cam0_optical"}
    rig_file.write_text(yaml.safe_dump({"cameras": [entry]}))
    want = make_camera(
        "test", "cam0", 640, 480, K_EXAMPLE, D_EXAMPLE, CAM_A.t, rvec=CAM_A.rvec.tolist()
    )
    for rig in (load_calibration(rig_file), load_partial_calibration(rig_file).complete({})):
        _same(rig["cam0"], want)
        assert rig["cam0"].frame_id == "cam0_optical"
    # The same file completes a pose-only camera as its camera_info would.
    pose_only = tmp_path / "poses.yaml"
    pose_only.write_text(
        yaml.safe_dump({"cameras": [{k: entry[k] for k in ("name", "rvec", "t")}]})
    )
    info = read_camera_info_yaml(tmp_path / "intrinsics" / "cam0.yaml")
    _same(load_partial_calibration(pose_only).complete({"cam0": info})["cam0"], want)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("plumb_bob", "equidistant"), r"narrow\.yaml: camera 'narrow_stereo': field 'distortion_"),
        (("data: [414.2, 0, 323.6, ", "data: ["), r"field 'camera_matrix': data has 6 entries"),
        (("image_height: 480\n", ""), r"field 'image_height': is missing"),
        (("rows: 3\n  cols: 3\n  data: [414.2", "rows: 1\n  cols: 9\n  data: [414.2"), "is 1x9"),
    ],
)
def test_camera_info_yaml_errors_name_file_camera_and_field(tmp_path, edit, match):
    path = tmp_path / "narrow.yaml"
    path.write_text(CAMERA_INFO_YAML.replace(*edit, 1))
    rig_file = tmp_path / "rig.yaml"
    rig_file.write_text(
        yaml.safe_dump(
            {
                "cameras": [
                    {"name": "c", "intrinsics": "narrow.yaml", "t": [0, 0, 1], "rvec": [0, 0, 0]}
                ]
            }
        )
    )
    with pytest.raises(CalibrationError, match=match):
        load_calibration(rig_file)


def test_missing_intrinsics_file_and_both_sources_are_errors(tmp_path):
    rig_file = tmp_path / "rig.yaml"
    entry = {"name": "c", "intrinsics": "absent.yaml", "t": [0, 0, 1], "rvec": [0, 0, 0]}
    rig_file.write_text(yaml.safe_dump({"cameras": [entry]}))
    with pytest.raises(CalibrationError, match=r"absent\.yaml: cannot be read"):
        load_calibration(rig_file)
    entry["K"] = K_EXAMPLE
    rig_file.write_text(yaml.safe_dump({"cameras": [entry]}))
    with pytest.raises(CalibrationError, match=r"camera 'c': field 'intrinsics': and 'K' both"):
        load_calibration(rig_file)
