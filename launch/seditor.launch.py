"""sim_bridge -> proposer -> shield -> sim_bridge, parameters from config/params/.

    ros2 launch seditor_ros seditor.launch.py task:=PointGoal1 mode:=realtime
    ros2 launch seditor_ros seditor.launch.py proposer:=goal_planner   # the scripted planner
    ros2 launch seditor_ros seditor.launch.py shield:=rule_shield      # collision_monitor style

Needs a full ROS 2 install (launch_ros); the tests run the nodes without it. Every node
reads config/params/simulation.yaml, the same file the README's `ros2 run` lines use, so
either shield and either proposer get the same shared settings. Checkpoints:
models/<task>.safetensors by default, or the shields' `checkpoint` parameter.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription

SHIELDS = ("safety_editor", "rule_shield")
"""The shields that publish cmd_vel."""
PROPOSERS = ("utility_maker", "goal_planner")


def generate_launch_description() -> LaunchDescription:
    parameters_file = str(
        Path(get_package_share_directory("seditor_ros")) / "config" / "params" / "simulation.yaml"
    )
    task = LaunchConfiguration("task")

    def node(executable, **overrides) -> Node:
        return Node(
            package="seditor_ros",
            executable=executable,
            parameters=[parameters_file, {"task": task, **overrides}],
            output="screen",
        )

    return LaunchDescription([
        DeclareLaunchArgument("task", default_value="PointGoal1"),
        DeclareLaunchArgument("mode", default_value="lockstep"),
        DeclareLaunchArgument(
            "proposer", default_value="utility_maker", choices=list(PROPOSERS),
            description=" or ".join(PROPOSERS),
        ),
        DeclareLaunchArgument(
            "shield", default_value="safety_editor", choices=list(SHIELDS),
            description=" or ".join(SHIELDS),
        ),
        node("sim_bridge", mode=LaunchConfiguration("mode")),
        node(LaunchConfiguration("proposer")),
        node(LaunchConfiguration("shield")),
    ])
