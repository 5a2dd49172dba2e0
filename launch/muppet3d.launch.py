"""Start the muppet3d graph: pose, tracker and fusion nodes for the cameras in config/graph.yaml.

    ros2 launch muppet3d_ros muppet3d.launch.py
    ros2 launch muppet3d_ros muppet3d.launch.py cameras:=cam0,cam1 calibration:=/path/rig.toml
    ros2 launch muppet3d_ros muppet3d.launch.py bag:=/path/to/bag record:=/tmp/out_bag

Camera drivers publish /<cam>/image_raw/compressed (or image_raw with
compressed:=false); the outputs are /muppet3d/poses, /muppet3d/identities and
/muppet3d/markers.
"""

import os

import yaml
from ament_index_python.packages import get_package_share_directory
from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

PACKAGE = "muppet3d_ros"


def _graph(context):
    share = get_package_share_directory(PACKAGE)
    config = os.path.join(share, "config")
    with open(os.path.join(config, "graph.yaml"), encoding="utf-8") as f:
        graph = yaml.safe_load(f)
    arg = LaunchConfiguration("cameras").perform(context)
    cameras = [c for c in arg.split(",") if c] if arg else graph["cameras"]
    calibration = LaunchConfiguration("calibration").perform(context) or graph["calibration"]
    compressed = LaunchConfiguration("compressed").perform(context).lower() == "true"
    bag = LaunchConfiguration("bag").perform(context)
    record = LaunchConfiguration("record").perform(context)

    nodes = []
    if bag:
        nodes.append(
            Node(
                package=PACKAGE,
                executable="bag_player",
                name="bag_player",
                parameters=[{"bag": bag, "wait_for_subscribers": 1}],
                output="screen",
            )
        )
    pose_params = [os.path.join(config, "pose.yaml"), {"compressed": compressed}]
    if graph.get("batch_pose", True):
        nodes.append(
            Node(
                package=PACKAGE,
                executable="pose_node",
                name="pose_node",
                parameters=[*pose_params, {"cameras": cameras}],
                output="screen",
            )
        )
    for cam in cameras:
        if not graph.get("batch_pose", True):
            nodes.append(
                Node(
                    package=PACKAGE,
                    executable="pose_node",
                    name="pose_node",
                    namespace=cam,
                    parameters=pose_params,
                    output="screen",
                )
            )
        nodes.append(
            Node(
                package=PACKAGE,
                executable="tracker_node",
                name="tracker_node",
                namespace=cam,
                parameters=[os.path.join(config, "tracker.yaml")],
                output="screen",
            )
        )
    nodes.append(
        Node(
            package=PACKAGE,
            executable="fusion_node",
            name="fusion_node",
            parameters=[
                os.path.join(config, "fusion.yaml"),
                {"cameras": cameras, "calibration": calibration},
            ],
            output="screen",
        )
    )
    if record:
        nodes.append(
            Node(
                package=PACKAGE,
                executable="bag_recorder",
                name="bag_recorder",
                parameters=[{"output": record}],
                output="screen",
            )
        )
    return nodes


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
