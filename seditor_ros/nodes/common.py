"""Pieces every node shares: declared parameters, checkpoint resolution, the velocity
command publisher, the main() runner."""

from __future__ import annotations

import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
import yaml
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import FloatingPointRange, IntegerRange, ParameterDescriptor
from rclpy.exceptions import ParameterException
from rclpy.executors import ExternalShutdownException, SingleThreadedExecutor
from rclpy.node import Node
from rclpy.qos import QoSProfile

from seditor_ros import contract

PACKAGE = "seditor_ros"


def declare(
    node: Node,
    name: str,
    default: Any,
    description: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    read_only: bool = True,
) -> Any:
    """Declare a described parameter and return its value.

    Read-only unless said otherwise: the nodes read most parameters once, at start-up; the
    few that may change at run time are validated by the node's parameter callback. A
    numeric range (integer for an int default) is enforced by rclpy itself (an override out
    of range raises InvalidParameterValueException).
    """
    descriptor = ParameterDescriptor(description=description, read_only=read_only)
    if minimum is not None and isinstance(default, int):
        upper = int(maximum) if maximum is not None else 2**31 - 1
        descriptor.integer_range = [IntegerRange(from_value=int(minimum), to_value=upper)]
    elif minimum is not None:
        upper = maximum if maximum is not None else 1e9
        descriptor.floating_point_range = [
            FloatingPointRange(from_value=float(minimum), to_value=float(upper))
        ]
    return node.declare_parameter(name, default, descriptor).value


def declare_task(node: Node) -> contract.ObservationLayout:
    """The `task` parameter, which fixes the robot and the observation layout."""
    task = declare(
        node,
        "task",
        "PointGoal1",
        f"Task whose robot and lidar groups the sensors describe: {', '.join(contract.TASK_NAMES)}",
    )
    return contract.layout_for_task(task)  # ValueError naming the valid tasks


def checkpoint_path(parameter_value: str, task: str) -> Path:
    """The `checkpoint` parameter, or the shipped models/<Task>.safetensors when empty."""
    if parameter_value:
        return Path(parameter_value).expanduser()
    name = f"{contract.parse_task(task).name}.safetensors"
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory(PACKAGE)) / "models" / name
    except (ImportError, LookupError, OSError):  # not found, or no AMENT_PREFIX_PATH
        # Not installed by colcon: the source tree's models/ (pip -e or a checkout).
        return Path(__file__).resolve().parents[2] / "models" / name


EDITOR_ONLY_PARAMETERS = ("checkpoint",)
"""safety_editor parameters that the other shields do not declare."""


def shared_shield_parameters(editor_parameters_file: str | Path) -> dict[str, Any]:
    """The topic, sync and fail-safe settings of a safety_editor params file, for any shield
    (the launch file gives them to rule_shield too, so swapping shields changes nothing
    else); without `task`, which the caller sets."""
    document = yaml.safe_load(Path(editor_parameters_file).read_text())
    parameters = dict(document["safety_editor"]["ros__parameters"])
    for name in ("task", *EDITOR_ONLY_PARAMETERS):
        parameters.pop(name, None)
    return parameters


class VelocityPublisher:
    """Normalized actions -> Twist or TwistStamped velocity commands on one topic.

    Fills one preallocated message in place: building a fresh message cost about as much
    as an edit. A TwistStamped command carries the given stamp (its proposal's or sensor
    set's), or the node's clock when there is none.
    """

    def __init__(self, node: Node, topic: str, robot: str, stamped: bool, frame_id: str,
                 qos: QoSProfile | int) -> None:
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
) -> int:
    """rclpy.init, build the node, spin until shutdown (or until `until(node)`); exit code
    1 if it refuses to start.

    Refusals (an invalid parameter, a ValueError, and the node's own `refusals` such as
    a bad checkpoint) are printed to stderr as one line that names the problem, so
    `ros2 run` and launch show why the node is not running.
    """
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
