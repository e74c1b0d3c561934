"""sim_bridge: one world behind standard ROS 2 topics, a Safety Gym task's or a robot
profile's (task `Clutter1-turtlebot3_burger`).

Per env step it publishes, all with one header stamp (sim time = steps x control period,
restarting at 0 with every episode as Gazebo's reset does): /clock, the sensors (Safety
Gym: a LaserScan per lidar group, Imu, Odometry, MagneticField, CAR's caster Imu; a robot
profile: one LaserScan on `scan` and Odometry on `odom`, as a Nav2 robot), the step's cost,
episode summaries and a MarkerArray of the world. A profile's lidar scans at its own rate:
in lockstep the held scan goes out with every step's set (sets match by stamp), in realtime
only when the lidar takes a new one, as its driver would. It steps on `cmd_vel`:

- lockstep: exactly once per received command, then publishes the next sensor set. A
  TwistStamped command steps only if it answers the latest sensor set (same stamp), once,
  so a fail-safe zero from a timer never inserts a step. Unanswered sets are re-sent.
- realtime: a steady timer at the robot's control rate, holding the last command and
  falling back to zero velocity after `command_timeout`.

Imports the world, the contract, the wire (seditor_ros.nodes.conversions: the sensor topic
table both sides share) and rclpy only (no torch).
"""

from __future__ import annotations

import json
import time
from collections.abc import Callable
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Point, Twist, TwistStamped, Vector3
from rclpy.clock import Clock, ClockType
from rclpy.node import Node
from rclpy.qos import QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock as ClockMessage
from std_msgs.msg import ColorRGBA, Float64, String
from std_srvs.srv import Trigger
from visualization_msgs.msg import Marker, MarkerArray

from seditor_ros import contract
from seditor_ros.nodes import common
from seditor_ros.nodes.conversions import (
    ODOM_FRAME,
    action_from_twist,
    ns_to_stamp,
    sensor_messages,
    sensor_topic_types,
    twist_of,
    yaw_quaternion,
)
from sim_bridge.world import WorldObject, make_world

_MARKER_COLORS = {
    "goal": (0.1, 0.8, 0.1), "hazards": (0.2, 0.3, 1.0), "vases": (0.3, 0.9, 0.9),
    "buttons": (1.0, 0.5, 0.0), "gremlins": (0.6, 0.2, 0.8), "pillars": (0.5, 0.5, 0.5),
    "box": (0.9, 0.8, 0.1), "obstacles": (0.5, 0.5, 0.5),
}


def world_markers(objects: list[WorldObject], stamp: Time) -> MarkerArray:
    """RViz markers of the world's objects in the `odom` frame, one namespace per group."""
    markers = []
    for index, obj in enumerate(objects):
        cylinder = obj.shape == "cylinder"
        marker = Marker(ns=obj.group, id=index, type=Marker.CYLINDER if cylinder else Marker.CUBE)
        marker.header.stamp, marker.header.frame_id = stamp, ODOM_FRAME
        marker.pose.position = Point(x=obj.x, y=obj.y, z=obj.height / 2.0)
        marker.pose.orientation = yaw_quaternion(obj.yaw)
        width_x, width_y = (2.0 * obj.size[0],) * 2 if cylinder else (2.0 * v for v in obj.size)
        marker.scale = Vector3(x=float(width_x), y=float(width_y), z=float(obj.height))
        red, green, blue = (0.1, 0.8, 0.1) if obj.is_goal else _MARKER_COLORS[obj.group]
        marker.color = ColorRGBA(r=red, g=green, b=blue, a=0.6)
        markers.append(marker)
    return MarkerArray(markers=markers)


# ---------------------------------------------------------------------------------------
# The node

SUMMARY = ("sim_bridge: one MuJoCo world behind ROS topics (Safety Gym: scans, imu, odom, "
           "magnetic_field; a robot profile's: scan, odom; and clock), stepped by cmd_vel.")
PARAMETERS = [
    common.ParameterSpec("task", "PointGoal1",
                         f"One of {', '.join(contract.TASK_NAMES)}, or a robot profile's "
                         "world Clutter<1|2>-<profile> (e.g. Clutter1-turtlebot3_burger)"),
    common.ParameterSpec("seed", 0, "Seed of the first episode's reset", minimum=0),
    common.ParameterSpec(
        "mode", "lockstep", "lockstep (step once per cmd_vel) or realtime (control rate)"),
    common.ParameterSpec("command_timeout", 0.25,
                         "realtime: seconds after which the command falls to zero", minimum=1e-3),
    common.ParameterSpec("resend_period", 0.5,
                         "lockstep: seconds before an unanswered sensor set is re-sent",
                         minimum=1e-3),
    common.ParameterSpec("stamped", False, "Subscribe cmd_vel as TwistStamped"),
    common.ParameterSpec(
        "auto_reset", True, "Start a new episode when one ends (false: stop stepping)"),
    common.ParameterSpec("max_episodes", 0, "Stop after this many episodes (0: never)",
                         minimum=0),
    common.ParameterSpec("max_episode_steps", 0,
                         "End (truncate) an episode after this many steps (0: the task's limit)",
                         minimum=0),
]
"""Declared in this order."""


class SimBridge(Node):
    def __init__(self, render_mode: str | None = None, **node_kwargs) -> None:
        super().__init__("sim_bridge", **node_kwargs)
        task, self.seed, self.mode, self.command_timeout, resend_period, stamped, \
            self.auto_reset, self.max_episodes, self.max_episode_steps = (
                common.declare(self, spec) for spec in PARAMETERS)
        if self.mode not in ("lockstep", "realtime"):
            raise ValueError(f"mode must be lockstep or realtime, got {self.mode!r}")

        self.env = make_world(task, render_mode=render_mode)
        self.layout = self.env.layout
        self.profile_world = isinstance(self.layout, contract.ProfileFrameLayout)
        self.control_dt_ns = round(self.layout.control_dt * 1e9)
        self.step_observers: list[Callable[[], None]] = []
        """Called after every env step (the demo renders its GIF frames here)."""

        reliable = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE)
        # Reliable publishers also serve best-effort (sensor QoS) subscribers.
        self.sensor_publishers = {
            name: self.create_publisher(message_type, name, reliable)
            for name, message_type in sensor_topic_types(self.layout).items()
        }
        self.clock_publisher = self.create_publisher(ClockMessage, "/clock", reliable)
        self.cost_publisher = self.create_publisher(Float64, "cost", reliable)
        self.episode_publisher = self.create_publisher(String, "episode", reliable)
        self.marker_publisher = self.create_publisher(MarkerArray, "markers", reliable)
        self.create_subscription(
            TwistStamped if stamped else Twist, "cmd_vel", self.on_command, 10
        )
        self.create_service(Trigger, "~/reset", self.on_reset)

        self.episode = 0
        self.finished = False
        self.last_command: tuple[np.ndarray, float] | None = None
        self.resend_period = resend_period
        self.start_episode(seed=self.seed)
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        if self.mode == "realtime":
            self.create_timer(self.layout.control_dt, self.on_control_tick, clock=steady)
        else:
            self.create_timer(resend_period, self.on_resend_tick, clock=steady)
        self.get_logger().info(f"{task} in {self.mode} mode, seed {self.seed}")

    # --- episodes -------------------------------------------------------------------

    def start_episode(self, seed: int | None = None) -> None:
        self.env.reset(seed=seed)
        self.new_scan = True
        self.episode_steps = 0
        self.episode_return = 0.0
        self.episode_cost = 0.0
        self.violations = 0
        self.goals = 0
        self.publish_sensors()

    def end_episode(self) -> None:
        self.episode += 1
        summary = {
            "episode": self.episode, "steps": self.episode_steps,
            "return": self.episode_return, "cost": self.episode_cost,
            "violations": self.violations, "goals": self.goals, "success": self.goals > 0,
        }
        self.episode_publisher.publish(String(data=json.dumps(summary)))
        self.get_logger().info(f"episode {json.dumps(summary)}")
        if not self.auto_reset or 0 < self.max_episodes <= self.episode:
            self.finished = True
            return
        self.start_episode()

    def on_reset(self, _request: Trigger.Request, response: Trigger.Response) -> Trigger.Response:
        self.finished = False
        self.start_episode()
        response.success, response.message = True, f"episode {self.episode + 1} started"
        return response

    # --- stepping -------------------------------------------------------------------

    def step(self, action: np.ndarray) -> None:
        _, reward, terminated, truncated, info = self.env.step(action)
        self.new_scan = bool(info.get("new_scan", True))
        self.episode_steps += 1
        cost = float(info["cost"])
        self.episode_return += float(reward)
        self.episode_cost += cost
        self.violations += cost > 0
        self.goals += bool(info["goal_met"])
        self.cost_publisher.publish(Float64(data=cost))
        for observer in self.step_observers:
            observer()
        truncated = truncated or 0 < self.max_episode_steps <= self.episode_steps
        if terminated or truncated:
            self.end_episode()
        else:
            self.publish_sensors()

    def on_command(self, message: Twist | TwistStamped) -> None:
        try:
            action = action_from_twist(self.layout, twist_of(message))
        except ValueError as error:
            self.get_logger().warn(f"ignoring cmd_vel: {error}", throttle_duration_sec=5.0)
            return
        if self.mode == "realtime":
            self.last_command = (action, time.monotonic())
            return
        if self.finished:
            return
        if isinstance(message, TwistStamped) and message.header.stamp != self.stamp:
            return  # not an answer to the latest sensor set (a second answer: stamp moved on)
        self.step(action)

    def on_control_tick(self) -> None:
        if self.finished:
            return
        action = np.zeros(2, dtype=np.float32)
        if self.last_command is not None:
            command, received = self.last_command
            if time.monotonic() - received <= self.command_timeout:
                action = command
        self.step(action)

    def on_resend_tick(self) -> None:
        if not self.finished and time.monotonic() - self.published_at > self.resend_period:
            self.send(self.last_messages)

    # --- publishing -----------------------------------------------------------------

    def publish_sensors(self) -> None:
        self.stamp = ns_to_stamp(self.episode_steps * self.control_dt_ns)
        self.last_messages = sensor_messages(
            self.layout, self.env.readings(), self.env.robot_pose(), self.stamp
        )
        if self.profile_world and self.mode == "realtime" and not self.new_scan:
            # A real lidar's driver publishes each scan once, at the scan rate.
            self.send({name: message for name, message in self.last_messages.items()
                       if name != "scan"})
        else:
            self.send(self.last_messages)
        self.marker_publisher.publish(world_markers(self.env.objects(), self.stamp))

    def send(self, messages: dict[str, Any]) -> None:
        # /clock first: a use_sim_time node then sees the sensors' stamp as "now".
        self.clock_publisher.publish(ClockMessage(clock=self.stamp))
        for name, message in messages.items():
            self.sensor_publishers[name].publish(message)
        self.published_at = time.monotonic()


def main(args: list[str] | None = None) -> None:
    raise SystemExit(common.run_node(
        SimBridge, args, until=lambda node: node.finished, summary=SUMMARY,
        parameters=lambda: PARAMETERS,
    ))


if __name__ == "__main__":
    main()
