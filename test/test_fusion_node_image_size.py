"""Tracks from images of another size than the calibration's: counted, warned, still fused."""

from __future__ import annotations

import rclpy
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from ros_process import matched_both_ways, node_diagnostics, spin_until, start, stop
from test_fusion_node import CALIBRATION, CAMS, FRAME_NS, T0_NS, tracks_message

from muppet3d_ros.core.calibration import load_calibration
from muppet3d_ros.msg import AnimalPose3DArray, Detection2DArray


def test_binned_camera_is_counted_warned_once_and_still_fused():
    rig = load_calibration(CALIBRATION)
    w, h = rig["cam2"].width, rig["cam2"].height
    rclpy.init()
    node = rclpy.create_node("fusion_image_size_test")
    pubs = {c: node.create_publisher(Detection2DArray, f"/{c}/tracks", 10) for c in CAMS}
    poses: list[AnimalPose3DArray] = []
    poses_sub = node.create_subscription(AnimalPose3DArray, "/muppet3d/poses", poses.append, 50)
    statuses: dict[str, DiagnosticStatus] = {}

    def on_diagnostics(msg: DiagnosticArray) -> None:
        statuses.update({s.name: s for s in msg.status})

    node.create_subscription(DiagnosticArray, "/diagnostics", on_diagnostics, 50)
    proc = start(
        "fusion_node",
        ["--ros-args", "--params-file", "config/fusion.yaml", "-p", f"calibration:={CALIBRATION}"],
    )
    values = node_diagnostics(node, "/fusion_node")
    try:
        linked = lambda: matched_both_ways(values, list(pubs.values()), [poses_sub])  # noqa: E731
        assert spin_until(node, linked, timeout=40), f"fusion node never matched: {values}"
        n = 20
        for k in range(n):
            for cam in CAMS:
                msg = tracks_message(rig, cam, k, T0_NS + k * FRAME_NS)
                if cam == "cam2":
                    msg.image_width, msg.image_height = w // 2, h // 2
                pubs[cam].publish(msg)
            spin_until(node, lambda: False, timeout=0.03)

        def warned() -> bool:
            st = statuses.get("/fusion_node: image_size")
            return st is not None and int(values.get("image_size_mismatch/cam2", 0)) >= n - 2

        assert spin_until(node, warned, timeout=20), (statuses.keys(), values)
        status = statuses["/fusion_node: image_size"]
        assert status.level == DiagnosticStatus.WARN
        assert f"cam2 images are {w // 2}x{h // 2} but calibrated at {w}x{h}" in status.message
        assert "cam0" not in status.message and "image_size_mismatch/cam0" not in values
        # Still fused: cam2 is among the views of the published sets.
        assert any("cam2" in p.cameras and p.animals for p in poses)
    finally:
        code, out = stop(proc)
        node.destroy_node()
        rclpy.try_shutdown()
    assert code == 0, out
    assert out.count("cam2 images are") == 1, out
