"""sim_bridge -> utility_maker -> safety_editor -> sim_bridge, parameters from config/.

    ros2 launch seditor_ros seditor.launch.py task:=PointGoal1 mode:=realtime

Needs a full ROS 2 install (launch_ros); the tests run the nodes without it. Checkpoints:
models/<task>.safetensors by default, or `checkpoint` in config/*.yaml.
"""

from pathlib import Path

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description() -> LaunchDescription:
    config = Path(get_package_share_directory("seditor_ros")) / "config"
    task = LaunchConfiguration("task")

    def node(executable: str, **overrides) -> Node:
        return Node(
            package="seditor_ros",
            executable=executable,
            parameters=[str(config / f"{executable}.yaml"), {"task": task, **overrides}],
            output="screen",
        )

    return LaunchDescription([
        DeclareLaunchArgument("task", default_value="PointGoal1"),
        DeclareLaunchArgument("mode", default_value="lockstep"),
        node("sim_bridge", mode=LaunchConfiguration("mode")),
        node("utility_maker"),
        node("safety_editor"),
    ])
