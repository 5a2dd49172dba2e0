"""Start the muppet3d graph: pose, tracker and fusion nodes for the cameras in config/graph.yaml.

    ros2 launch muppet3d_ros muppet3d.launch.py
    ros2 launch muppet3d_ros muppet3d.launch.py cameras:=cam0,cam1 calibration:=/path/rig.toml
    ros2 launch muppet3d_ros muppet3d.launch.py skeleton:=mouse calibration:=/path/calibration.toml
    ros2 launch muppet3d_ros muppet3d.launch.py bag:=/path/to/bag record:=/tmp/out_bag
    ros2 launch muppet3d_ros muppet3d.launch.py bag:=/path/to/bag use_sim_time:=true rviz:=true
    ros2 launch muppet3d_ros muppet3d.launch.py calibration:=/path/calibration.toml \
        cameras:=A,B image_topics:=A=/flir_0/image_raw/compressed,B=/flir_1/image_raw/compressed \
        params_file:=/path/lab_params.yaml

With bag:=, the player plays the recording's images, camera_info, calibration
and tf; recorded detections, tracks and fused outputs are left out, as the
graph makes its own (play_detections:=true plays the recorded detections
instead of the images, and starts no pose node). use_sim_time:=true has the
player publish /clock from the recording and every node follow it.

Camera drivers publish /<cam>/image_raw/compressed (or image_raw with
compressed:=false); image_topics:= remaps a camera's input to its driver's
topic, so a calibration's camera names (an Anipose "A") need not be the
drivers' namespaces (the graph's own topics stay under /A). params_file:= is
the lab's parameters YAML (keys /fusion_node, /cam0/tracker_node, /**, ...),
read after the shipped config/ files, before the launch arguments. The outputs
are /muppet3d/poses, /muppet3d/identities and /muppet3d/markers. skeleton:=
(a shipped skeleton's name, e.g. mouse, or a skeleton YAML path; default
config/graph.yaml's) goes to every node that reads keypoints. The node list
comes from muppet3d_ros.live.graph.node_specs, the same list `muppet3d demo`
starts without a launch system; with one_process:=true (or config/graph.yaml's
one_process) those nodes run inside one graph_node.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from muppet3d_ros.live.graph import (
    NodeSpec,
    load_graph_config,
    node_specs,
    player_spec,
    share_dir,
)

PACKAGE = "muppet3d_ros"


def _node(
    spec: NodeSpec,
    sim_time: bool,
    lab_params: str = "",
    remappings: list[tuple[str, str]] | None = None,
) -> Node:
    return Node(
        package=PACKAGE,
        executable=spec.executable,
        name=spec.name,
        namespace=spec.namespace or None,
        parameters=[
            *spec.params_files,
            *([lab_params] if lab_params else []),
            spec.params,
            {"use_sim_time": sim_time},
        ],
        remappings=remappings or [],
        output="screen",
    )


def image_remaps(text: str, cameras: list[str], compressed: bool) -> list[tuple[str, str]]:
    """``cam=topic,cam=topic`` -> remap rules from each camera's image input to ``topic``."""
    suffix = "image_raw/compressed" if compressed else "image_raw"
    rules = []
    for item in filter(None, (part.strip() for part in text.split(","))):
        cam, sep, topic = item.partition("=")
        if not sep or not topic:
            raise RuntimeError(f"image_topics item {item!r} is not camera=topic")
        if cam not in cameras:
            raise RuntimeError(f"image_topics names camera {cam!r}, not one of {cameras}")
        rules.append((f"/{cam}/{suffix}", topic))
    return rules


def _graph(context):
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    cameras = [c for c in arg("cameras").split(",") if c] or None
    skeleton = {"skeleton": arg("skeleton") or load_graph_config().get("skeleton", "pigeon")}
    specs = node_specs(
        cameras=cameras,
        calibration=arg("calibration") or None,
        compressed=arg("compressed").lower() == "true",
    )
    for spec in specs:  # pose, tracker and fusion nodes: each reads keypoints
        spec.params.update(skeleton)
    sim_time = arg("use_sim_time").lower() == "true"
    lab = arg("params_file")
    fusion = next(s for s in specs if s.executable == "fusion_node")
    remaps = image_remaps(
        arg("image_topics"), fusion.params["cameras"], arg("compressed").lower() == "true"
    )
    detections = arg("play_detections").lower() == "true"
    if detections:
        specs = [s for s in specs if s.executable != "pose_node"]
    # Made from the separate nodes' specs: graph_node runs them under the same names.
    player = (
        player_spec(arg("bag"), specs, detections=detections, publish_clock=sim_time)
        if arg("bag")
        else None
    )
    one = arg("one_process").lower() or str(load_graph_config().get("one_process", False))
    if one.lower() == "true":
        params = {
            "cameras": fusion.params["cameras"],
            "calibration": fusion.params["calibration"],
            "compressed": arg("compressed").lower() == "true",
            "pose": not detections,
            "params_file": lab,
            **skeleton,
        }
        specs = [NodeSpec("graph_node", "graph_node", params=params)]
    reads_images = ("pose_node", "graph_node")
    nodes = [
        _node(spec, sim_time, lab, remaps if spec.executable in reads_images else None)
        for spec in specs
    ]
    if player is not None:
        # The player keeps wall time: it is the clock's source.
        nodes.insert(0, _node(player, False, lab))
    if arg("record"):
        recorder = NodeSpec("bag_recorder", "bag_recorder", params={"output": arg("record")})
        nodes.append(_node(recorder, sim_time, lab))
    if arg("rviz").lower() == "true":
        config = str(share_dir() / "config" / "muppet3d.rviz")
        nodes.append(
            Node(
                package="rviz2",
                executable="rviz2",
                arguments=["-d", config],
                parameters=[{"use_sim_time": sim_time}],
                output="screen",
            )
        )
    return nodes


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("cameras", default_value="", description="comma-separated"),
            DeclareLaunchArgument("calibration", default_value=""),
            DeclareLaunchArgument(
                "skeleton",
                default_value="",
                description="shipped skeleton name (pigeon, mouse, fly, human) or skeleton YAML "
                "path, for every node (default: config/graph.yaml's)",
            ),
            DeclareLaunchArgument("compressed", default_value="true"),
            DeclareLaunchArgument("bag", default_value="", description="replay this bag"),
            DeclareLaunchArgument("record", default_value="", description="record to this bag"),
            DeclareLaunchArgument(
                "play_detections",
                default_value="false",
                description="with bag: play its recorded detections instead of its images",
            ),
            DeclareLaunchArgument(
                "use_sim_time", default_value="false", description="follow the bag's /clock"
            ),
            DeclareLaunchArgument("rviz", default_value="false", description="start RViz"),
            DeclareLaunchArgument(
                "params_file",
                default_value="",
                description="the lab's parameters YAML, read after the shipped config/ files",
            ),
            DeclareLaunchArgument(
                "image_topics",
                default_value="",
                description="cam=topic,...: each camera's image input from its driver's topic",
            ),
            DeclareLaunchArgument(
                "one_process",
                default_value="",
                description="true: pose, tracker and fusion nodes in one graph_node process; "
                "false: a process per node (default: config/graph.yaml)",
            ),
            OpaqueFunction(function=_graph),
        ]
    )
