"""Shared by the node tests (no tests here): an rclpy harness with its own Context and
executor, a scripted sensor source publishing real bridge messages, checkpoints."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from seditor_ros import contract


class RosHarness:
    """One test's ROS world: its own Context, one executor, spin loops bounded in time."""

    def __init__(self) -> None:
        import torch

        # One inference thread, as the executables run (common.run_node): two threads on
        # two busy cores make every edit wait for the other thread, 10x slower loops.
        self._torch_threads = torch.get_num_threads()
        torch.set_num_threads(1)
        self.context = Context()
        rclpy.init(context=self.context)
        self.executor = SingleThreadedExecutor(context=self.context)
        self.nodes: list[Node] = []

    def add(self, node: Node) -> Node:
        self.executor.add_node(node)
        self.nodes.append(node)
        return node

    def kwargs(self, **parameters: Any) -> dict[str, Any]:
        """Node constructor arguments: this context and parameter overrides."""
        return {
            "context": self.context,
            "parameter_overrides": [
                Parameter(name, value=value) for name, value in parameters.items()
            ],
        }

    def helper_node(self, name: str = "test_helper") -> Node:
        return self.add(rclpy.create_node(name, context=self.context))

    def spin_until(self, condition: Callable[[], bool], timeout: float = 10.0) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if condition():
                return True
            self.executor.spin_once(timeout_sec=0.005)
        return condition()

    def spin_for(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.executor.spin_once(timeout_sec=0.005)

    def close(self) -> None:
        for node in self.nodes:
            self.executor.remove_node(node)
            node.destroy_node()
        self.executor.shutdown()
        rclpy.shutdown(context=self.context)
        import torch

        torch.set_num_threads(self._torch_threads)


def random_readings(
    layout: contract.ObservationLayout, rng: np.random.Generator
) -> contract.SensorReadings:
    """Plausible sensor values: some rays hit something, the rest see nothing (+inf)."""
    ranges = {}
    for group in layout.groups:
        distances = rng.uniform(0.2, 5.0, layout.rays).astype(np.float32)
        distances[rng.random(layout.rays) < 0.5] = np.inf
        ranges[group] = distances
    quaternion = rng.normal(size=4)
    return contract.SensorReadings(
        accelerometer=rng.normal(size=3),
        velocimeter=rng.normal(size=3),
        gyro=rng.normal(size=3),
        magnetometer=rng.normal(size=3),
        ranges=ranges,
        caster_quaternion=quaternion / np.linalg.norm(quaternion),
        caster_angular_velocity=rng.normal(size=3),
    )


class SensorSource:
    """Publishes sensor sets as the bridge does (the wire's message builders), step by step."""

    def __init__(self, node: Node, layout: contract.ObservationLayout) -> None:
        from seditor_ros.nodes.conversions import sensor_topic_types

        self.layout = layout
        self.publishers = {
            name: node.create_publisher(message_type, name, 10)
            for name, message_type in sensor_topic_types(layout).items()
        }
        self.step = 0

    def publish(
        self,
        readings: contract.SensorReadings,
        stamp_ns: int | None = None,
        skip: tuple[str, ...] = (),
    ) -> int:
        """Publish one set (all topics but `skip`); returns its stamp in nanoseconds."""
        from seditor_ros.nodes.conversions import ns_to_stamp, sensor_messages

        if stamp_ns is None:
            self.step += 1
            stamp_ns = self.step * 20_000_000
        messages = sensor_messages(self.layout, readings, (0.0, 0.0, 0.0), ns_to_stamp(stamp_ns))
        for name, message in messages.items():
            if name not in skip:
                self.publishers[name].publish(message)
        return stamp_ns


def random_checkpoint(
    directory: Path, task: str = "PointGoal1", seed: int = 0, edit_gate: bool = False
) -> Path:
    """A checkpoint in the real format whose UM and SE (and gate, if asked) do something.

    Freshly initialised policies output exactly zero (their last layer starts at zero),
    which would make every edit the identity; seeded noise on every tensor fixes that.
    """
    import torch

    from seditor_ros.policy.checkpoint import load_checkpoint, save_checkpoint
    from seditor_ros.policy.inference import save_initial_checkpoint

    path = directory / f"{task}-seed{seed}{'-gated' if edit_gate else ''}.safetensors"
    if not path.exists():
        save_initial_checkpoint(path, task, seed, edit_gate=edit_gate)
        tensors, metadata = load_checkpoint(path)
        generator = torch.Generator().manual_seed(seed)
        noisy = {
            name: value + 0.1 * torch.randn(value.shape, generator=generator)
            for name, value in tensors.items()
        }
        save_checkpoint(path, noisy, metadata)
    return path


def record_lockstep_loop(
    ros: RosHarness, robot: str = "point"
) -> tuple[list[tuple[int, np.ndarray]], list[float]]:
    """Subscribe to a stamped lockstep loop: the (stamp, action) of each step's command, as
    the bridge steps on them, and each step's cost; both lists fill while `ros` spins."""
    from geometry_msgs.msg import TwistStamped
    from std_msgs.msg import Float64

    from seditor_ros.nodes import conversions

    helper = ros.helper_node()
    commands: list[tuple[int, np.ndarray]] = []
    costs: list[float] = []

    def on_command(message: TwistStamped) -> None:
        stamp_ns = conversions.stamp_to_ns(message.header.stamp)
        if stamp_ns > 10**12:
            return  # a fail-safe zero stamped with wall time: the bridge ignores it
        if commands and commands[-1][0] == stamp_ns:
            return  # a second answer to a re-sent set: the bridge steps once
        commands.append((stamp_ns, conversions.action_from_twist(robot, message.twist)))

    helper.create_subscription(TwistStamped, "cmd_vel", on_command, 100)
    helper.create_subscription(Float64, "cost", lambda message: costs.append(message.data), 100)
    return commands, costs


def over_ros(action: np.ndarray, robot: str = "point") -> np.ndarray:
    """The action after a trip through a Twist, as the receiving node sees it."""
    from seditor_ros.nodes import conversions

    return conversions.action_from_twist(robot, conversions.twist_from_action(robot, action))


def run_shield_in_env(
    task: str,
    seed: int,
    steps: int,
    propose: Callable[[np.ndarray], np.ndarray],
    edit: Callable[[np.ndarray, np.ndarray], np.ndarray],
) -> tuple[list[np.ndarray], list[np.ndarray], list[float]]:
    """proposer -> editor run directly in the gym env, each action passed through a Twist as
    over DDS: the (proposals, executed actions, costs) a lockstep ROS loop must reproduce."""
    from sim_bridge.world import SafetyGymEnv

    env = SafetyGymEnv(task)
    robot = env.robot.name
    stack = contract.FrameStack()
    observation = stack.reset(env.reset(seed=seed)[0])
    proposals, actions, costs = [], [], []
    for _ in range(steps):
        proposal = over_ros(propose(observation), robot)
        action = over_ros(edit(observation, proposal), robot)
        frame, _, terminated, truncated, info = env.step(action)
        proposals.append(proposal)
        actions.append(action)
        costs.append(info["cost"])
        observation = stack.reset(env.reset()[0]) if terminated or truncated else stack.push(frame)
    return proposals, actions, costs
