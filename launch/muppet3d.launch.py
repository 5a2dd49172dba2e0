"""Start the muppet3d graph: pose, tracker and fusion nodes for the cameras in config/graph.yaml.

    ros2 launch muppet3d_ros muppet3d.launch.py
    ros2 launch muppet3d_ros muppet3d.launch.py cameras:=cam0,cam1 calibration:=/path/rig.toml
    ros2 launch muppet3d_ros muppet3d.launch.py bag:=/path/to/bag record:=/tmp/out_bag

Camera drivers publish /<cam>/image_raw/compressed (or image_raw with
compressed:=false); the outputs are /muppet3d/poses, /muppet3d/identities and
/muppet3d/markers. The node list comes from muppet3d_ros.graph.node_specs, the
same list `muppet3d demo` starts without a launch system.
"""

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from muppet3d_ros.graph import NodeSpec, node_specs

PACKAGE = "muppet3d_ros"


def _node(spec: NodeSpec) -> Node:
    return Node(
        package=PACKAGE,
        executable=spec.executable,
        name=spec.name,
        namespace=spec.namespace or None,
        parameters=[*spec.params_files, spec.params],
        output="screen",
    )


def _graph(context):
    def arg(name: str) -> str:
        return LaunchConfiguration(name).perform(context)

    cameras = [c for c in arg("cameras").split(",") if c] or None
    specs = node_specs(
        cameras=cameras,
        calibration=arg("calibration") or None,
        compressed=arg("compressed").lower() == "true",
    )
    if arg("bag"):
        specs.insert(
            0,
            NodeSpec(
                "bag_player", "bag_player", params={"bag": arg("bag"), "wait_for_subscribers": 1}
            ),
        )
    if arg("record"):
        specs.append(NodeSpec("bag_recorder", "bag_recorder", params={"output": arg("record")}))
    return [_node(spec) for spec in specs]


def generate_launch_description():
    return LaunchDescription(
        [
            DeclareLaunchArgument("cameras", default_value="", description="comma-separated"),
            DeclareLaunchArgument("calibration", default_value=""),
            DeclareLaunchArgument("compressed", default_value="true"),
            DeclareLaunchArgument("bag", default_value="", description="replay this bag"),
            DeclareLaunchArgument("record", default_value="", description="record to this bag"),
            OpaqueFunction(function=_graph),
        ]
    )
