"""The package is laid out and installs the way a ROS 2 lab expects."""

from __future__ import annotations

import ast
import importlib.metadata
import os
import shutil
import subprocess
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
NODES = ["pose_node", "tracker_node", "fusion_node", "bag_player", "bag_recorder"]


def console_scripts() -> dict[str, str]:
    """Console script name -> ``module:function``, as the installed package declares them."""
    dist = importlib.metadata.distribution("muppet3d_ros")
    return {ep.name: ep.value for ep in dist.entry_points if ep.group == "console_scripts"}


def test_layout_and_manifests() -> None:
    for path in [
        "package.xml",
        "setup.py",
        "setup.cfg",
        "resource/muppet3d_ros",
        "msg/package.xml",
        "msg/CMakeLists.txt",
        "README.md",
        "Makefile",
        ".ci/run",
        "config",
        "launch",
        "bags",
    ]:
        assert (ROOT / path).exists(), path
    pkg = ET.parse(ROOT / "package.xml").getroot()
    assert pkg.get("format") == "3"
    assert pkg.findtext("name") == "muppet3d_ros"
    deps = {e.text for e in pkg.iter("exec_depend")}
    assert {
        "rclpy",
        "muppet3d_msgs",
        "sensor_msgs",
        "visualization_msgs",
        "diagnostic_msgs",
    } <= deps
    assert "install_scripts=$base/lib/muppet3d_ros" in (ROOT / "setup.cfg").read_text()
    msgs = ET.parse(ROOT / "msg" / "package.xml").getroot()
    assert msgs.findtext("name") == "muppet3d_msgs"
    cmake = (ROOT / "msg" / "CMakeLists.txt").read_text()
    for msg in (ROOT / "msg" / "msg").glob("*.msg"):
        assert f'"msg/{msg.name}"' in cmake, f"{msg.name} is not generated"


def test_every_node_entry_point_resolves() -> None:
    scripts = console_scripts()
    assert set(NODES) | {"muppet3d"} <= set(scripts)
    for name, target in scripts.items():
        module, func = target.split(":")
        code = f"import {module} as m; assert callable(m.{func})"
        run = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
        assert run.returncode == 0, f"{name} -> {target}: {run.stderr[-800:]}"


def test_launch_file_compiles_and_names_existing_executables() -> None:
    from muppet3d_ros.live.graph import node_specs

    source = (ROOT / "launch" / "muppet3d.launch.py").read_text()
    tree = ast.parse(source)
    compile(source, "muppet3d.launch.py", "exec")
    in_launch = {
        node.args[0].value
        for node in ast.walk(tree)
        if isinstance(node, ast.Call)
        and getattr(node.func, "id", "") == "NodeSpec"
        and node.args
        and isinstance(node.args[0], ast.Constant)
    }
    specs = node_specs(cameras=["cam0", "cam1"], batch_pose=False)
    graph = {s.executable for s in specs}
    assert graph == {"pose_node", "tracker_node", "fusion_node"}
    assert {s.fqn for s in specs} >= {"/cam0/pose_node", "/cam1/tracker_node", "/fusion_node"}
    assert in_launch == {"bag_player", "bag_recorder", "graph_node"}
    assert in_launch | graph <= set(console_scripts())
    for spec in specs:
        for path in spec.params_files:
            assert Path(path).exists(), path


@pytest.mark.skipif(
    shutil.which("colcon", path=str(Path(sys.executable).parent)) is None,
    reason="colcon is installed by make setup",
)
def test_colcon_builds_both_packages_and_installs_every_node(tmp_path: Path) -> None:
    venv = Path(sys.executable).parent.parent
    env = {
        **os.environ,
        "CMAKE_PREFIX_PATH": str(venv),
        "AMENT_PREFIX_PATH": str(venv),
        "PATH": f"{venv / 'bin'}:{os.environ['PATH']}",
    }
    cmd = [
        str(venv / "bin" / "colcon"),
        "--log-base",
        str(tmp_path / "log"),
        "build",
        "--base-paths",
        str(ROOT),
        str(ROOT / "msg"),
        "--build-base",
        str(tmp_path / "build"),
        "--install-base",
        str(tmp_path / "install"),
        "--cmake-args",
        f"-DPython3_EXECUTABLE={sys.executable}",
        "-DBUILD_TESTING=OFF",
    ]
    run = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=600)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    lib = tmp_path / "install" / "muppet3d_ros" / "lib" / "muppet3d_ros"
    for exe in [*NODES, "muppet3d"]:
        assert (lib / exe).is_file() and os.access(lib / exe, os.X_OK), exe
    share = tmp_path / "install" / "muppet3d_msgs" / "share" / "muppet3d_msgs" / "msg"
    assert (share / "AnimalPose3DArray.msg").exists()
    assert (
        tmp_path
        / "install"
        / "muppet3d_ros"
        / "share"
        / "muppet3d_ros"
        / "launch"
        / "muppet3d.launch.py"
    ).exists()
