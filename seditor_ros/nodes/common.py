"""Pieces every node shares: declared parameters, checkpoint resolution, the velocity
command publisher, the main() runner."""

from __future__ import annotations

import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from seditor_ros import contract
from seditor_ros.profiles import load_profile

PACKAGE = "seditor_ros"


@dataclass(frozen=True)
class ParameterSpec:
    """One ROS parameter: what the node declares and what `--help` prints."""

    name: str
    default: Any
    description: str
    minimum: float | None = None
    """Numeric range (an integer range for an int default), enforced by rclpy itself."""
    maximum: float | None = None
    read_only: bool = True
    """The nodes read most parameters once, at start-up; the few that change at run time
    are validated by the node's parameter callback."""

    @property
    def type_name(self) -> str:
        return {bool: "bool", int: "integer", float: "double", str: "string"}[type(self.default)]


def declare(node: Node, spec: ParameterSpec) -> Any:
    """Declare a described parameter and return its value (an override out of its range
    raises InvalidParameterValueException)."""
    descriptor = ParameterDescriptor(description=spec.description, read_only=spec.read_only)
    if spec.minimum is not None and isinstance(spec.default, int):
        upper = int(spec.maximum) if spec.maximum is not None else 2**31 - 1
        descriptor.integer_range = [IntegerRange(from_value=int(spec.minimum), to_value=upper)]
    elif spec.minimum is not None:
        upper = spec.maximum if spec.maximum is not None else 1e9
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(spec.minimum), to_value=float(upper))
        ]
    return node.declare_parameter(spec.name, spec.default, descriptor).value


TASK = ParameterSpec(
    "task", "PointGoal1",
    f"Task whose robot and lidar groups the sensors describe: {', '.join(contract.TASK_NAMES)} "
    "(ignored with robot_profile)",
)
ROBOT_PROFILE = ParameterSpec(
    "robot_profile", "",
    "A robot profile (config/robots/<name>.yaml: a shipped name such as turtlebot3_burger, "
    "or a path): the node reads one LaserScan on scan and nav_msgs/Odometry on odom as that "
    "robot's, and its speeds scale the commands; empty: the task's Safety Gym robot",
)
TASK_PARAMETERS = [TASK, ROBOT_PROFILE]
"""Declared first: they fix the robot and the observation layout every other default
follows."""
DEFAULT_LAYOUT = contract.layout_for_task(TASK.default)
"""The layout --help shows the task-dependent defaults for."""


def declare_task(node: Node, profiles: bool = True) -> contract.TaskLayout:
    """The `task` (and, where `profiles`, the `robot_profile`) parameter: the robot and the
    observation layout (a profile's with the goal, as the UM sees it; a drop-in editor reads
    less). The proposal nodes read Safety Gym tasks only: a profile world's goal is no
    sensor topic."""
    task = declare(node, TASK)
    profile = declare(node, ROBOT_PROFILE) if profiles else ""
    if profile:
        return contract.ProfileFrameLayout(load_profile(profile), goal=True)  # ProfileError
    return contract.layout_for_task(task)  # ValueError naming the valid tasks


def model_name(layout: contract.TaskLayout, task: str) -> str:
    """The shipped model's name (models/<name>.safetensors): a robot profile's for a
    profile layout, else the Safety Gym task's."""
    if isinstance(layout, contract.ProfileFrameLayout):
        return layout.robot
    return contract.parse_task(task).name


HELP_FLAGS = ("-h", "--help")


def help_requested(args: list[str]) -> bool:
    """`-h` or `--help` anywhere on the command line (before or after --ros-args)."""
    return any(arg in HELP_FLAGS for arg in args)


def help_text(executable: str, summary: str, parameters: list[ParameterSpec]) -> str:
    """What `<executable> --help` prints: usage, what the node does, every parameter."""
    lines = [
        f"usage: {executable} [--ros-args [--params-file FILE] [-p NAME:=VALUE] "
        "[-r FROM:=TO] ...]",
        "",
        summary,
        "",
        f"Parameters (defaults for task {TASK.default}; task-dependent defaults follow the "
        "task's robot):",
    ]
    for spec in parameters:
        traits = [spec.type_name, f"default {spec.default!r}"]
        if spec.minimum is not None and spec.maximum is not None:
            traits.append(f"range {spec.minimum:g} .. {spec.maximum:g}")
        elif spec.minimum is not None:
            traits.append(f"at least {spec.minimum:g}")
        traits.append("read-only" if spec.read_only else "settable at run time")
        lines += [f"  {spec.name} ({', '.join(traits)})", f"      {spec.description}"]
    return "\n".join(lines)


def checkpoint_path(parameter_value: str, model: str) -> Path:
    """The `checkpoint` parameter, or the shipped models/<model>.safetensors when empty
    (`model`: a Safety Gym task, or a robot profile's name: model_name)."""
    if parameter_value:
        return Path(parameter_value).expanduser()
    name = f"{model}.safetensors"
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "models" / name
    except (ImportError, LookupError, OSError):  # not found, or no AMENT_PREFIX_PATH
        # Not installed by colcon: the source tree's models/ (pip -e or a checkout).
        return Path(__file__).resolve().parents[2] / "models" / name


class VelocityPublisher:
    """Normalized actions -> Twist or TwistStamped velocity commands on one topic.

    Fills one preallocated message in place: building a fresh message cost about as much
    as an edit. A TwistStamped command carries the given stamp (its proposal's or sensor
    set's), or the node's clock when there is none.
    """

    def __init__(self, node: Node, topic: str, robot: str | contract.TaskLayout, stamped: bool,
                 frame_id: str, qos: QoSProfile | int) -> None:
        self.node, self.robot, self.stamped = node, robot, stamped
        self.publisher = node.create_publisher(TwistStamped if stamped else Twist, topic, qos)
        self.message = TwistStamped() if stamped else Twist()
        if stamped:
            self.message.header.frame_id = frame_id

    def publish(self, action: np.ndarray, stamp: Time | None = None) -> None:
        twist = self.message.twist if self.stamped else self.message
        twist.linear.x, twist.angular.z = contract.action_to_velocity(self.robot, action)
        if self.stamped:
            self.message.header.stamp = (
                stamp if stamp is not None else self.node.get_clock().now().to_msg()
            )
        self.publisher.publish(self.message)

    def destroy(self) -> None:
        self.node.destroy_publisher(self.publisher)


def run_node(
    make_node: Callable[[], Node],
    args: list[str] | None = None,
    *,
    refusals: tuple[type[Exception], ...] = (),
    until: Callable[[Node], bool] | None = None,
    parameters: Callable[[], list[ParameterSpec]] | None = None,
    summary: str = "",
) -> int:
    """rclpy.init, build the node, spin until shutdown (or until `until(node)`); exit code
    1 if it refuses to start. With -h or --help (and `parameters`), print the node's
    parameters and exit 0 without starting anything.

    Refusals (an invalid parameter, a ValueError, and the node's own `refusals` such as
    a bad checkpoint) are printed to stderr as one line that names the problem, so
    `ros2 run` and launch show why the node is not running.
    """
    command_line = sys.argv if args is None else args
    if parameters is not None and help_requested(command_line[1:]):
        # Before rclpy.init: no node, no publisher, nothing reaches cmd_vel.
        print(help_text(Path(command_line[0]).name, summary, parameters()))
        return 0
    rclpy.init(args=args)
    try:
        node = make_node()
    except (ParameterException, ValueError, *refusals) as error:
        print(f"refusing to start: {error}", file=sys.stderr)
        rclpy.try_shutdown()
        return 1
    if "torch" in sys.modules:  # a policy node: one inference thread is fastest per edit
        sys.modules["torch"].set_num_threads(1)
    executor = SingleThreadedExecutor()
    executor.add_node(node)
    try:
        while rclpy.ok() and not (until is not None and until(node)):
            executor.spin_once(timeout_sec=0.1)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except Exception:
        # SIGTERM/SIGINT shut the context down under a running callback, whose publish
        # then fails: that is an orderly exit, anything else is a real error.
        if rclpy.ok():
            raise
    finally:
        executor.shutdown()
        node.destroy_node()
        rclpy.try_shutdown()
    return 0
