"""The file check of a calibration: duplicates, cameras facing away, unit slips, intrinsics."""

from __future__ import annotations

import copy

import cv2
import numpy as np
import pytest
from realdata import REALDATA

from muppet3d_ros.cli import main
from muppet3d_ros.core.calibration import load_calibration, save_calibration
from muppet3d_ros.core.calibration_health import calibration_problems, common_volume
from muppet3d_ros.core.camera import Rig
from muppet3d_ros.sim.rig import make_rig
from muppet3d_ros.sim.scenario import Scenario
from muppet3d_ros.sim.sequence import generate

EXAMPLE = "config/calibration_example.yaml"
MOUSE = REALDATA / "mouse-4cam"


def _kinds(rig: Rig) -> list[tuple[str, tuple[str, ...], str]]:
    return [(p.kind, p.cameras, p.severity) for p in calibration_problems(rig)]


def _turned(rig: Rig, name: str, rotation: np.ndarray) -> Rig:
    """``rig`` with camera ``name`` turned by ``rotation`` (in its own frame) about its centre."""
    cams = [copy.deepcopy(c) for c in rig]
    for cam in cams:
        if cam.name == name:
            centre = cam.center
            cam.R = rotation @ cam.R
            cam.t = -cam.R @ centre
    return Rig(cams, rig.world_frame)


def test_mouse_session_calibration_names_side_and_top_as_duplicates():
    problems = calibration_problems(load_calibration(MOUSE / "calibration.toml"))
    assert [(p.kind, p.cameras, p.severity) for p in problems] == [
        ("duplicate", ("side", "top"), "error")
    ]
    assert "identical extrinsics and intrinsics" in problems[0].text
    assert "restore" in problems[0].text  # and says how to fix it


@pytest.mark.parametrize("n_cameras", [2, 3, 4, 6, 8])
def test_good_rigs_pass_clean(n_cameras):
    assert calibration_problems(load_calibration(EXAMPLE)) == []
    assert calibration_problems(make_rig(n_cameras, seed=n_cameras)) == []


def test_the_simulators_rig_passes_clean():
    seq = generate(Scenario(n_animals=1, duration_s=0.1, seed=3, width=1280, height=720))
    assert calibration_problems(seq.rig) == []


def test_a_camera_turned_round_faces_away():
    rig = load_calibration(EXAMPLE)
    turned = _turned(rig, "cam1", np.diag([-1.0, 1.0, -1.0]))  # 180 deg about its y axis
    problems = calibration_problems(turned)
    assert [(p.kind, p.cameras, p.severity) for p in problems] == [
        ("facing_away", ("cam1",), "error")
    ]
    assert "180 deg off its optical axis, behind it" in problems[0].text


def test_a_camera_aimed_elsewhere_is_a_warning_and_a_small_turn_is_nothing():
    rig = load_calibration(EXAMPLE)
    yaw = cv2.Rodrigues(np.array([0.0, np.deg2rad(60), 0.0]))[0]
    assert _kinds(_turned(rig, "cam2", yaw)) == [("facing_away", ("cam2",), "warn")]
    small = cv2.Rodrigues(np.array([0.0, np.deg2rad(20), 0.0]))[0]
    assert _kinds(_turned(rig, "cam2", small)) == []


def test_millimetres_read_as_metres_are_a_unit_slip(tmp_path):
    save_calibration(load_calibration(EXAMPLE), tmp_path / "mm.toml", unit_scale=0.001)
    problems = calibration_problems(load_calibration(tmp_path / "mm.toml", unit_scale=1.0))
    assert [(p.kind, p.cameras, p.severity) for p in problems] == [("unit", (), "error")]
    assert "millimetres read as metres" in problems[0].text
    # The mouse rig too (0.29 m across, in millimetres).
    mouse = load_calibration(MOUSE / "calibration.toml", unit_scale=1.0)
    assert ("unit", (), "error") in _kinds(mouse)


def test_one_camera_in_another_unit_is_named():
    rig = load_calibration(EXAMPLE)
    rig["cam2"].t = rig["cam2"].t * 1000  # this camera's translation in millimetres
    kinds = _kinds(rig)
    assert ("unit", ("cam2",), "error") in kinds
    # The common volume is the others' still: no camera is said to face away.
    assert all(kind == "unit" for kind, _, _ in kinds), kinds


def test_near_coincident_cameras_are_a_warning():
    rig = load_calibration(EXAMPLE)
    rig["cam3"].R = rig["cam1"].R.copy()
    rig["cam3"].t = rig["cam1"].t + np.array([0.005, 0.0, 0.0])
    assert _kinds(rig) == [("duplicate", ("cam1", "cam3"), "warn")]


def test_same_intrinsics_alone_are_no_duplicate():
    rig = load_calibration(EXAMPLE)  # four cameras with one K and one t, turned apart
    assert len({c.K.tobytes() for c in rig}) == 1 and len({c.t.tobytes() for c in rig}) == 1
    assert calibration_problems(rig) == []


def test_common_volume_is_where_the_axes_meet_despite_one_stray_camera():
    rig = load_calibration(EXAMPLE)
    volume = common_volume(list(rig))
    assert volume.finite
    # As the file says, to the 6 digits its rotations are written with.
    np.testing.assert_allclose(volume.centre, [0.0, 0.0, 0.3], atol=1e-4)
    stray = _turned(rig, "cam0", cv2.Rodrigues(np.array([0.0, np.deg2rad(30), 0.0]))[0])
    np.testing.assert_allclose(common_volume(list(stray)).centre, volume.centre, atol=0.02)
    # Parallel axes meet at infinity: the volume is the direction they share.
    cams = [copy.deepcopy(rig["cam0"]) for _ in range(3)]
    for i, cam in enumerate(cams):
        cam.name = f"c{i}"
        cam.t = cam.t + np.array([0.3 * i, 0.0, 0.0])
    parallel = common_volume(cams)
    assert not parallel.finite
    np.testing.assert_allclose(parallel.centre, rig["cam0"].R[2], atol=1e-12)
    assert calibration_problems(Rig(cams)) == []


def test_check_calibration_command_exits_by_severity(capsys):
    assert main(["check-calibration", EXAMPLE]) == 0
    assert "0 errors, 0 warnings" in capsys.readouterr().out
    assert main(["check-calibration", str(MOUSE / "calibration.toml")]) == 1
    out = capsys.readouterr().out
    assert "error [duplicate] cameras 'side' and 'top'" in out
    assert "1 errors, 0 warnings" in out
    assert main(["check-calibration", "no/such/rig.yaml"]) == 2
    assert "does not exist" in capsys.readouterr().err
