"""sim_bridge -> proposer -> shield -> sim_bridge, parameters from config/.

    ros2 launch seditor_ros seditor.launch.py task:=PointGoal1 mode:=realtime
    ros2 launch seditor_ros seditor.launch.py proposer:=goal_planner   # the scripted planner
    ros2 launch seditor_ros seditor.launch.py shield:=rule_shield      # collision_monitor style

Needs a full ROS 2 install (launch_ros); the tests run the nodes without it. Checkpoints:
models/<task>.safetensors by default, or `checkpoint` in config/*.yaml. The config files
match stamps (sensor_sync: stamp), which works in both bridge modes since the bridge stamps
every sensor of a step alike; a real robot's drivers need sensor_sync: latest.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument, OpaqueFunction
from launch.substitutions import LaunchConfiguration, PathJoinSubstitution
from launch_ros.actions import Node

from launch import LaunchDescription
from seditor_ros.nodes import common

SHIELDS = ("safety_editor", "rule_shield")
"""The shields that publish cmd_vel; either one reads its own config/<shield>.yaml."""


def generate_launch_description() -> LaunchDescription:
    config = Path(get_package_share_directory("seditor_ros")) / "config"
    task = LaunchConfiguration("task")
    proposer = LaunchConfiguration("proposer")

    def node(executable, parameters_file, **overrides) -> Node:
        return Node(
            package="seditor_ros",
            executable=executable,
            parameters=[parameters_file, {"task": task, **overrides}],
            output="screen",
        )

    def shield_node(context) -> list[Node]:
        shield = LaunchConfiguration("shield").perform(context)
        shared = common.shared_shield_parameters(config / "safety_editor.yaml")
        return [node(shield, str(config / f"{shield}.yaml"), **shared)]

    return LaunchDescription([
        DeclareLaunchArgument("task", default_value="PointGoal1"),
        DeclareLaunchArgument("mode", default_value="lockstep"),
        DeclareLaunchArgument(
            "proposer", default_value="utility_maker", description="utility_maker or goal_planner"
        ),
        DeclareLaunchArgument(
            "shield", default_value="safety_editor", choices=list(SHIELDS),
            description=" or ".join(SHIELDS),
        ),
        node("sim_bridge", str(config / "sim_bridge.yaml"), mode=LaunchConfiguration("mode")),
        node(proposer, PathJoinSubstitution([str(config), [proposer, ".yaml"]])),
        OpaqueFunction(function=shield_node),
    ])
