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
        "CMakeLists.txt",
        "setup.py",
        "setup.cfg",
        "resource/muppet3d_ros",
        "msg",
        "README.md",
        "Makefile",
        ".ci/run",
        "config",
        "launch",
        "bags",
    ]:
        assert (ROOT / path).exists(), path
    # One package, so that colcon's and rosdep's crawls (which stop at the
    # first package.xml) find everything: it generates its own interfaces.
    assert not list(ROOT.glob("*/package.xml"))
    pkg = ET.parse(ROOT / "package.xml").getroot()
    assert pkg.get("format") == "3"
    assert pkg.findtext("name") == "muppet3d_ros"
    assert pkg.findtext("export/build_type") == "ament_cmake"
    assert pkg.findtext("member_of_group") == "rosidl_interface_packages"
    deps = {e.text for e in pkg.iter("exec_depend")}
    assert {"rclpy", "sensor_msgs", "visualization_msgs", "diagnostic_msgs"} <= deps
    assert "rosidl_default_generators" in {e.text for e in pkg.iter("buildtool_depend")}
    assert "install_scripts=$base/lib/muppet3d_ros" in (ROOT / "setup.cfg").read_text()
    cmake = (ROOT / "CMakeLists.txt").read_text()
    msgs = sorted((ROOT / "msg").glob("*.msg"))
    assert msgs
    for msg in msgs:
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
    assert in_launch == {"bag_recorder", "graph_node"}
    assert in_launch | graph | {"bag_player"} <= set(console_scripts())
    for spec in specs:
        for path in spec.params_files:
            assert Path(path).exists(), path


def test_a_paced_replay_waits_longer_for_a_capture_and_overrides_still_win() -> None:
    from muppet3d_ros.live.graph import node_specs

    def by_exe(specs):
        return {s.executable: s.params for s in specs}

    live = by_exe(node_specs(cameras=["cam0"]))
    paced = by_exe(node_specs(cameras=["cam0"], paced=True))
    assert "batch_wait_s" not in live["pose_node"] and "sync.deadline_s" not in live["fusion_node"]
    assert paced["pose_node"]["batch_wait_s"] == 0.25
    assert paced["fusion_node"]["sync.deadline_s"] == 0.5
    over = {"fusion_node": {"sync.deadline_s": 2.0, "mode": "paper"}}
    mine = by_exe(node_specs(cameras=["cam0"], overrides=over, paced=True))["fusion_node"]
    assert mine["sync.deadline_s"] == 2.0 and mine["mode"] == "paper"


@pytest.mark.skipif(
    shutil.which("colcon", path=str(Path(sys.executable).parent)) is None,
    reason="colcon is installed by make setup",
)
def test_plain_colcon_build_of_a_workspace_builds_messages_and_nodes(tmp_path: Path) -> None:
    # A lab's workspace: the repository in src/, colcon with no paths named.
    (tmp_path / "src").mkdir()
    (tmp_path / "src" / "muppet3d_ros").symlink_to(ROOT, target_is_directory=True)
    venv = Path(sys.executable).parent.parent
    env = {
        **os.environ,
        "CMAKE_PREFIX_PATH": str(venv),
        "AMENT_PREFIX_PATH": str(venv),
        "PATH": f"{venv / 'bin'}:{os.environ['PATH']}",
    }
    colcon = str(venv / "bin" / "colcon")
    listed = subprocess.run(
        [colcon, "--log-base", str(tmp_path / "log"), "list", "--names-only"],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert listed.stdout.split() == ["muppet3d_ros"], listed.stdout + listed.stderr
    cmd = [
        colcon,
        "--log-base",
        str(tmp_path / "log"),
        "build",
        "--cmake-args",
        f"-DPython3_EXECUTABLE={sys.executable}",
        "-DBUILD_TESTING=OFF",
    ]
    run = subprocess.run(cmd, cwd=tmp_path, env=env, capture_output=True, text=True, timeout=900)
    assert run.returncode == 0, run.stdout[-2000:] + run.stderr[-2000:]
    site = next((tmp_path / "install" / "muppet3d_ros" / "lib").glob("python3*/site-packages"))
    generated = site / "muppet3d_ros" / "msg" / "_detection2_d_array.py"
    assert generated.exists() and (site / "muppet3d_ros" / "nodes" / "graph_node.py").exists()
    lib = tmp_path / "install" / "muppet3d_ros" / "lib" / "muppet3d_ros"
    for exe in [*NODES, "muppet3d"]:
        assert (lib / exe).is_file() and os.access(lib / exe, os.X_OK), exe
    share = tmp_path / "install" / "muppet3d_ros" / "share" / "muppet3d_ros" / "msg"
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


def test_first_install_on_a_full_disk_stops_before_pip_and_says_what_to_free(
    tmp_path: Path,
) -> None:
    # A copy of the set-up's inputs, and a df that reports 2 GB free everywhere.
    for name in ["scripts/setup_venv.sh", *(p.name for p in ROOT.glob("*requirements*.txt"))]:
        (tmp_path / name).parent.mkdir(parents=True, exist_ok=True)
        shutil.copy(ROOT / name, tmp_path / name)
    shutil.copy(ROOT / "constraints.txt", tmp_path / "constraints.txt")
    fake = tmp_path / "fakebin"
    fake.mkdir()
    (fake / "df").write_text(
        "#!/bin/sh\necho 'Filesystem 1048576-blocks Used Available Capacity Mounted on'\n"
        "echo 'fake 100000 98000 2000 98% /'\n"
    )
    (fake / "df").chmod(0o755)
    env = {**os.environ, "PATH": f"{fake}:{os.environ['PATH']}", "TMPDIR": str(tmp_path)}
    run = subprocess.run(
        ["bash", str(tmp_path / "scripts" / "setup_venv.sh")],
        env=env,
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert run.returncode == 1, run.stdout + run.stderr
    assert "not enough free disk" in run.stderr and "free: 2000 MB" in run.stderr, run.stderr
    assert "installing pinned dependencies" not in run.stdout
    assert not (tmp_path / ".venv").exists()  # the next run checks again


def test_the_readme_stays_short():
    lines = (ROOT / "README.md").read_text().splitlines()
    assert len(lines) < 200, f"README.md has {len(lines)} lines; move details to docs/"
