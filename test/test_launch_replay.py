"""The launch file's replay: what the bag player plays, /clock and sim time, with launch stubbed.

``launch`` and ``launch_ros`` are not installable here, so this runs the launch
file's own graph function against stand-ins that record what it asks for.
"""

from __future__ import annotations

import importlib.util
import sys
import types

import pytest
from ros_process import ROOT

SAMPLE = str(ROOT / "bags" / "sample" / "bag")


class _Recorded:
    def __init__(self, *args, **kwargs):
        self.args, self.kwargs = args, kwargs


@pytest.fixture
def launch_file(monkeypatch):
    launch = types.ModuleType("launch")
    launch.LaunchDescription = _Recorded
    actions = types.ModuleType("launch.actions")
    actions.DeclareLaunchArgument = _Recorded
    actions.OpaqueFunction = _Recorded
    substitutions = types.ModuleType("launch.substitutions")

    class LaunchConfiguration:
        def __init__(self, name):
            self.name = name

        def perform(self, context):
            return context[self.name]

    substitutions.LaunchConfiguration = LaunchConfiguration
    launch_ros = types.ModuleType("launch_ros")
    ros_actions = types.ModuleType("launch_ros.actions")
    ros_actions.Node = _Recorded
    for name, module in {
        "launch": launch,
        "launch.actions": actions,
        "launch.substitutions": substitutions,
        "launch_ros": launch_ros,
        "launch_ros.actions": ros_actions,
    }.items():
        monkeypatch.setitem(sys.modules, name, module)
    spec = importlib.util.spec_from_file_location(
        "muppet3d_launch", ROOT / "launch/muppet3d.launch.py"
    )
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    defaults = {
        a.args[0]: a.kwargs["default_value"]
        for a in module.generate_launch_description().args[0][:-1]
    }

    def nodes(**args):
        # A process per node, so that each node's parameters can be seen.
        return module._graph({**defaults, "one_process": "false", **args})

    return nodes


def _by_executable(nodes):
    return {n.kwargs["executable"]: n for n in nodes}


def test_bag_replay_plays_sources_not_recorded_detections(launch_file):
    nodes = _by_executable(launch_file(bag=SAMPLE))
    params = nodes["bag_player"].kwargs["parameters"]
    topics = params[-2]["topics"]
    assert "/cam0/image_raw/compressed" in topics and "/tf_static" in topics
    assert not any(t.endswith("/detections") for t in topics)
    assert params[-2]["publish_clock"] is False
    assert {"pose_node", "tracker_node", "fusion_node"} <= set(nodes)
    # It plays once each node's end of every link it reads has matched too.
    graph = [f"/cam{k}/tracker_node" for k in range(4)]
    assert params[-2]["wait_for_nodes"] == ["/pose_node", *graph, "/fusion_node"]


def test_sim_time_has_the_player_publish_clock_and_the_nodes_follow_it(launch_file):
    nodes = launch_file(bag=SAMPLE, use_sim_time="true", rviz="true")
    by_exe = _by_executable(nodes)
    assert by_exe["bag_player"].kwargs["parameters"][-2]["publish_clock"] is True
    assert by_exe["bag_player"].kwargs["parameters"][-1] == {"use_sim_time": False}
    for exe in ("pose_node", "tracker_node", "fusion_node", "rviz2"):
        assert by_exe[exe].kwargs["parameters"][-1] == {"use_sim_time": True}, exe
    assert by_exe["rviz2"].kwargs["arguments"][1].endswith("muppet3d.rviz")


def test_recorded_detections_only_when_asked(launch_file):
    nodes = _by_executable(launch_file(bag=SAMPLE, play_detections="true"))
    topics = nodes["bag_player"].kwargs["parameters"][-2]["topics"]
    assert "/cam0/detections" in topics and "/cam0/image_raw/compressed" not in topics
    assert "pose_node" not in nodes
    waits = nodes["bag_player"].kwargs["parameters"][-2]["wait_for_nodes"]
    assert waits == [*(f"/cam{k}/tracker_node" for k in range(4)), "/fusion_node"]


def test_one_process_runs_the_graph_in_graph_node(launch_file):
    nodes = _by_executable(launch_file(bag=SAMPLE, one_process="true"))
    assert {"graph_node", "bag_player"} == set(nodes)
    # The nodes inside graph_node keep their names, so the player waits on the same ones.
    assert "/fusion_node" in nodes["bag_player"].kwargs["parameters"][-2]["wait_for_nodes"]
    params = nodes["graph_node"].kwargs["parameters"][-2]
    assert params["cameras"] == ["cam0", "cam1", "cam2", "cam3"] and params["pose"] is True
    detections = _by_executable(launch_file(bag=SAMPLE, one_process="true", play_detections="true"))
    assert detections["graph_node"].kwargs["parameters"][-2]["pose"] is False
    # config/graph.yaml's default: a process per node.
    assert "graph_node" not in _by_executable(launch_file(bag=SAMPLE, one_process=""))


def test_skeleton_reaches_every_node_that_reads_keypoints(launch_file):
    def skeletons(nodes):
        # parameters: the node's files, its own parameters, use_sim_time
        own = {n.kwargs["executable"]: n.kwargs["parameters"][-2] for n in nodes}
        return {exe: p["skeleton"] for exe, p in own.items() if "skeleton" in p}

    default = skeletons(launch_file())
    assert set(default) == {"pose_node", "tracker_node", "fusion_node"}
    assert set(default.values()) == {"pigeon"}  # config/graph.yaml's
    mouse = skeletons(launch_file(skeleton="mouse", play_detections="true", bag=SAMPLE))
    assert mouse == {"tracker_node": "mouse", "fusion_node": "mouse"}
    assert skeletons(launch_file(skeleton="fly", one_process="true")) == {"graph_node": "fly"}


def test_a_labs_parameter_file_comes_after_the_shipped_ones_for_every_node(launch_file, tmp_path):
    lab = str(tmp_path / "lab.yaml")
    nodes = launch_file(bag=SAMPLE, record=str(tmp_path / "out"), params_file=lab)
    for node in nodes:
        params = node.kwargs["parameters"]
        # The shipped files, then the lab's, then the launch's own values and use_sim_time.
        assert params[-3] == lab, node.kwargs["executable"]
        assert all(isinstance(p, str) for p in params[:-2])
    one = _by_executable(launch_file(one_process="true", params_file=lab))
    assert one["graph_node"].kwargs["parameters"][-2]["params_file"] == lab


def test_image_topics_remap_each_cameras_input_to_its_drivers_topic(launch_file):
    topics = "cam0=/flir_0/image_raw/compressed,cam2=/flir_2/image_raw/compressed"
    nodes = _by_executable(launch_file(image_topics=topics))
    rules = [("/cam0/image_raw/compressed", "/flir_0/image_raw/compressed")]
    rules += [("/cam2/image_raw/compressed", "/flir_2/image_raw/compressed")]
    assert nodes["pose_node"].kwargs["remappings"] == rules
    assert nodes["fusion_node"].kwargs["remappings"] == []
    raw = _by_executable(launch_file(image_topics="cam1=/usb/image", compressed="false"))
    assert raw["pose_node"].kwargs["remappings"] == [("/cam1/image_raw", "/usb/image")]
    # One process: the rules go to graph_node, which passes them to the pose node inside.
    one = _by_executable(launch_file(image_topics=topics, one_process="true"))
    assert one["graph_node"].kwargs["remappings"] == rules
    with pytest.raises(RuntimeError, match="names camera 'cam9', not one of"):
        launch_file(image_topics="cam9=/x")
    with pytest.raises(RuntimeError, match="is not camera=topic"):
        launch_file(image_topics="cam0")
