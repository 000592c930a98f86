"""ROS 2 launch file for the shatter node (for users who have ROS 2).

    ros2 launch launch_scripts/shatter.launch.py scene:=/path/robot.urdf namespace:=/lab

Arguments: scene (URDF or mesh; empty: the bundled scene), namespace, name,
use_sim_time, localhost (loopback-only DDS), record (an .mcap path; empty:
no recording), params_file (a ROS 2 parameters YAML; empty: none), shatter
(the binary; default: target/release/shatter next to this file, built by
launch_scripts/run_node.sh if missing). The node is a plain executable
(not an ament package target), started with --ros-args like any rclcpp node.
"""

import os

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.actions import ExecuteProcess
from launch.substitutions import LaunchConfiguration

HERE = os.path.dirname(os.path.abspath(__file__))


def _node(context):
    get = lambda k: LaunchConfiguration(k).perform(context)
    cmd = [get("shatter"), "node"] if get("shatter") else [os.path.join(HERE, "run_node.sh")]
    if get("scene"):
        cmd += ["--scene", get("scene")]
    if get("localhost").lower() in ("1", "true", "yes"):
        cmd += ["--localhost"]
    if get("record"):
        cmd += ["--record", get("record")]
    ros = ["--ros-args", "-r", f"__node:={get('name')}", "-p", f"use_sim_time:={get('use_sim_time')}"]
    if get("namespace") not in ("", "/"):
        ros += ["-r", f"__ns:={get('namespace')}"]
    if get("params_file"):
        ros += ["--params-file", get("params_file")]
    return [ExecuteProcess(cmd=cmd + ros, output="screen", sigterm_timeout="10")]


def generate_launch_description():
    default_bin = os.path.join(HERE, "..", "target", "release", "shatter")
    args = [
        DeclareLaunchArgument("scene", default_value="", description="URDF or mesh (empty: bundled scene)"),
        DeclareLaunchArgument("namespace", default_value="/", description="node namespace"),
        DeclareLaunchArgument("name", default_value="shatter", description="node name"),
        DeclareLaunchArgument("use_sim_time", default_value="false", description="follow /clock"),
        DeclareLaunchArgument("localhost", default_value="false", description="loopback-only DDS"),
        DeclareLaunchArgument("record", default_value="", description="record to this .mcap"),
        DeclareLaunchArgument("params_file", default_value="", description="ROS 2 parameters YAML"),
        DeclareLaunchArgument(
            "shatter",
            default_value=default_bin if os.path.exists(default_bin) else "",
            description="the shatter binary (empty: launch_scripts/run_node.sh builds it)",
        ),
    ]
    return LaunchDescription(args + [OpaqueFunction(function=_node)])
