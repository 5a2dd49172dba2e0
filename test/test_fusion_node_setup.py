"""The fusion node in this process: calibration sources, start-up warnings, tf, parameters."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from rcl_interfaces.srv import SetParameters
from rclpy.parameter import Parameter
from scipy.spatial.transform import Rotation
from sensor_msgs.msg import CameraInfo
from tf2_msgs.msg import TFMessage

from muppet3d_ros.core.calibration import load_calibration, save_calibration
from muppet3d_ros.msg import Detection2DArray
from muppet3d_ros.nodes import fusion_node
from muppet3d_ros.nodes.fusion_node import FusionNode
from muppet3d_ros.nodes.qos import latched_qos

EXAMPLE = "config/calibration_example.yaml"
CAM12 = ("cam1", "cam2")


@pytest.fixture
def graph(in_process):
    """A starter: a fusion node with config/fusion.yaml and the given parameters ->
    (fusion node, probe node, spin)."""

    def start(*params: str):
        return in_process(FusionNode, "--params-file", "config/fusion.yaml", *params)

    return start


def test_camera_info_gives_the_intrinsics_the_file_leaves_out(graph, tmp_path):
    full = load_calibration(EXAMPLE)
    doc = yaml.safe_load(Path(EXAMPLE).read_text())
    for entry in doc["cameras"][1:3]:
        del entry["K"], entry["dist"]
    path = tmp_path / "extrinsics.yaml"
    path.write_text(yaml.safe_dump(doc))
    fusion, probe, spin = graph("-p", f"calibration:={path}")
    assert fusion.fusion is None and sorted(fusion.info_subs) == ["cam1", "cam2"]
    pubs = {c: probe.create_publisher(CameraInfo, f"/{c}/camera_info", 10) for c in CAM12}
    infos = {}
    for cam in CAM12:
        info = CameraInfo(width=1280, height=720, distortion_model="plumb_bob")
        info.k = [900.0, 0.0, 640.0, 0.0, 905.0, 360.0, 0.0, 0.0, 1.0]
        info.d = [0.01, 0.0, 0.0, 0.0, 0.0]
        info.header.frame_id = f"{cam}_optical_frame"
        infos[cam] = info

    def publish_until_fused() -> bool:
        for cam, pub in pubs.items():
            pub.publish(infos[cam])
        return fusion.fusion is not None

    assert spin(publish_until_fused)
    np.testing.assert_array_equal(fusion.rig["cam1"].K, np.reshape(infos["cam1"].k, (3, 3)))
    assert (fusion.rig["cam2"].width, fusion.rig["cam2"].height) == (1280, 720)
    np.testing.assert_array_equal(fusion.rig["cam0"].K, full["cam0"].K)
    np.testing.assert_allclose(fusion.rig["cam2"].t, full["cam2"].t)
    assert fusion.info_subs == {}  # done with camera_info once the rig is made


def test_without_calibration_it_says_every_few_seconds_what_to_pass(graph, capfd, monkeypatch):
    monkeypatch.setattr(fusion_node, "NO_CALIBRATION_WARN_S", 0.3)
    _, _, spin = graph()
    spin(lambda: False, timeout=1.0)
    err = capfd.readouterr().err
    assert err.count("no rig calibration after") >= 2, err
    assert "pass -p calibration:=<rig.yaml" in err
    assert "RigCalibration on /muppet3d/calibration" in err and "0 publishers now" in err


def test_anipose_file_in_metres_without_unit_scale_warns_naming_the_parameter(
    graph, capfd, tmp_path
):
    save_calibration(load_calibration(EXAMPLE), tmp_path / "rig.toml", unit_scale=1.0)
    text = (tmp_path / "rig.toml").read_text().split("[metadata]")[0]
    (tmp_path / "rig.toml").write_text(text)
    fusion, _, _ = graph("-p", f"calibration:={tmp_path / 'rig.toml'}")
    err = capfd.readouterr().err
    assert "mm apart" in err and "-p calibration_unit_scale:=" in err, err
    assert fusion.diagnostics.counters["calibration/implausible_unit"] == 1


def test_unit_scale_parameter_fixes_it(graph, capfd, tmp_path):
    save_calibration(load_calibration(EXAMPLE), tmp_path / "rig.toml", unit_scale=1.0)
    text = (tmp_path / "rig.toml").read_text().split("[metadata]")[0]
    (tmp_path / "rig.toml").write_text(text)
    path = tmp_path / "rig.toml"
    fusion, _, _ = graph("-p", f"calibration:={path}", "-p", "calibration_unit_scale:=1.0")
    assert "apart" not in capfd.readouterr().err
    np.testing.assert_allclose(fusion.rig["cam0"].t, load_calibration(EXAMPLE)["cam0"].t)


def test_tf_static_carries_every_camera_pose_of_the_calibration(graph):
    rig = load_calibration(EXAMPLE)
    _, probe, spin = graph("-p", f"calibration:={EXAMPLE}")
    got: list[TFMessage] = []
    probe.create_subscription(TFMessage, "/tf_static", got.append, latched_qos())
    assert spin(lambda: bool(got))
    transforms = {t.child_frame_id: t for t in got[-1].transforms}
    assert sorted(transforms) == sorted(c.frame_id for c in rig)
    for cam in rig:
        tf = transforms[cam.frame_id]
        assert tf.header.frame_id == "world"
        q = tf.transform.rotation
        rotation = Rotation.from_quat([q.x, q.y, q.z, q.w]).as_matrix()
        v = tf.transform.translation
        # The transform takes camera coordinates to world ones: a point 2 m in
        # front of the camera lands where the calibration says.
        ahead = np.array([0.1, -0.2, 2.0])
        world = rotation @ ahead + [v.x, v.y, v.z]
        np.testing.assert_allclose(cam.to_camera(world), ahead, atol=1e-9)


def _set(probe, spin, node: str, **values):
    """Call ``<node>/set_parameters`` as ``ros2 param set`` does; the results, in order."""
    client = probe.create_client(SetParameters, f"{node}/set_parameters")
    assert spin(client.service_is_ready)
    request = SetParameters.Request(
        parameters=[
            Parameter(name.replace("__", "."), value=value).to_parameter_msg()
            for name, value in values.items()
        ]
    )
    future = client.call_async(request)
    assert spin(future.done)
    return future.result().results


def test_set_parameters_refuses_fixed_and_wrong_values_and_applies_the_rest(graph):
    fusion, probe, spin = graph("-p", f"calibration:={EXAMPLE}")
    refused = _set(
        probe,
        spin,
        "/fusion_node",
        cameras=["cam9"],
        algorithm__smoothing__accel_std=1.0,
        algorithm__skeleton__min_samples=5,
    )
    assert [r.successful for r in refused] == [False, False, False]
    assert all("read-only" in r.reason for r in refused), refused
    (banana,) = _set(probe, spin, "/fusion_node", algorithm__triangulation__reproj_gate_px="banana")
    assert not banana.successful and "expected a float" in banana.reason
    (negative,) = _set(probe, spin, "/fusion_node", algorithm__triangulation__min_views=0)
    assert not negative.successful and negative.reason
    assert fusion.config.triangulation.min_views == 2
    (ok,) = _set(probe, spin, "/fusion_node", algorithm__triangulation__reproj_gate_px=12)
    assert ok.successful, ok.reason
    assert fusion.fusion.config.triangulation.reproj_gate_px == 12.0
    (ok,) = _set(probe, spin, "/fusion_node", algorithm__skeleton__enabled=False)
    assert ok.successful, ok.reason
    assert not fusion.fusion._skeleton.config.enabled  # applied, not only recorded
    assert fusion.get_parameter("cameras").value == ["cam0", "cam1", "cam2", "cam3"]


def test_diagnostics_warn_for_inputs_without_publisher_and_error_without_calibration(graph):
    _, probe, spin = graph()
    statuses: dict[str, DiagnosticStatus] = {}
    probe.create_subscription(
        DiagnosticArray,
        "/diagnostics",
        lambda m: statuses.update({s.name: s for s in m.status}),
        10,
    )
    assert spin(lambda: "/fusion_node: input /cam1/tracks" in statuses)
    cam1 = statuses["/fusion_node: input /cam1/tracks"]
    assert (cam1.level, cam1.message, cam1.hardware_id) == (
        DiagnosticStatus.WARN,
        "no publisher",
        "cam1",
    )
    calibration = statuses["/fusion_node: calibration"]
    assert calibration.level == DiagnosticStatus.ERROR
    assert "/fusion_node: fusion" in statuses
    # A publisher that sends nothing: still WARN once the input has been silent too long.
    probe.create_publisher(Detection2DArray, "/cam1/tracks", 10)
    silent = "/fusion_node: input /cam1/tracks"
    assert spin(lambda: statuses[silent].message.startswith("no data for"), timeout=8)
    assert statuses[silent].level == DiagnosticStatus.WARN
