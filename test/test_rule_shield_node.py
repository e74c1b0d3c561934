"""rule_shield over real DDS: the rule-based shield behind the editor's topics, with the
editor's fail-safes (shared code): it stops the robot before an obstacle, passes a clearly
safe proposal, reads no goal lidar, and fails safe naming the cause."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped, Vector3
from rclpy.parameter import Parameter, parameter_dict_from_yaml_file
from test_nodes_support import SensorSource, random_readings

from seditor_ros import contract
from seditor_ros.nodes.conversions import ns_to_stamp, stamp_to_ns
from seditor_ros.nodes.rule_shield import RuleShield

LAYOUT = contract.layout_for_task("PointGoal1")
CONFIG = Path(__file__).resolve().parents[1] / "config"


def readings_with_hazard_ahead(distance: float | None) -> contract.SensorReadings:
    """Nothing seen anywhere, except (if given) a hazard `distance` m straight ahead."""
    readings = random_readings(LAYOUT, np.random.default_rng(0))
    for group in LAYOUT.groups:
        readings.ranges[group] = np.full(LAYOUT.rays, np.inf, dtype=np.float32)
    if distance is not None:
        readings.ranges["hazards"][[63, 0, 1]] = distance
    return readings


def test_rule_shield_node_stops_passes_and_fails_safe(ros) -> None:
    shield = ros.add(RuleShield(**ros.kwargs(task="PointGoal1", sensor_sync="latest")))
    helper = ros.helper_node()
    source = SensorSource(helper, LAYOUT)
    proposals = helper.create_publisher(Twist, "cmd_vel_proposal", 10)
    commands: list[Twist] = []
    helper.create_subscription(Twist, "cmd_vel", commands.append, 10)
    statuses: list[DiagnosticStatus] = []
    helper.create_subscription(
        DiagnosticArray, "/diagnostics", lambda array: statuses.extend(array.status), 10
    )
    assert not shield.get_subscriptions_info_by_topic("/scan/goal")

    def drive(readings, forward: float, seconds: float = 0.6, skip=()) -> tuple[float, float]:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            source.publish(readings, skip=skip)
            proposals.publish(Twist(linear=Vector3(x=forward), angular=Vector3(z=0.3)))
            ros.spin_for(0.02)
        return commands[-1].linear.x, commands[-1].angular.z

    # Clear: the proposal passes unchanged (up to the float32 action round trip).
    forward, turn = drive(readings_with_hazard_ahead(None), 0.5)
    assert (forward, turn) == contract.action_to_velocity(
        "point", contract.velocity_to_action("point", 0.5, 0.3))
    # A hazard 0.15 m ahead, inside the stop circle: zero command.
    assert drive(readings_with_hazard_ahead(0.15), 0.5) == (0.0, 0.0)
    # 0.6 m ahead: the approach model slows a full-speed command, it does not stop it.
    forward, _ = drive(readings_with_hazard_ahead(0.6), 1.0)
    assert 0.0 < forward < 1.0
    # The IMU driver dies: zero velocity, the cause named like the editor names it.
    commands.clear()
    drive(readings_with_hazard_ahead(None), 0.5, seconds=1.0, skip=("imu",))
    assert commands and commands[-1].linear.x == 0.0
    assert any("older than 0.25 s on /imu" in status.message for status in statuses[-5:])


def test_the_simulation_params_file_gives_the_rule_shield_the_editors_settings(ros) -> None:
    """config/params/simulation.yaml (as the launch file and the README use it): the shared
    settings are parameters the rule shield declares, and with them it edits the bridge's
    stamped sensor sets and stamped proposals as the editor does (sensor_sync: stamp)."""
    values = parameter_dict_from_yaml_file(
        str(CONFIG / "params" / "simulation.yaml"), target_nodes=["/**"],
    )
    settings = {name: Parameter.from_parameter_msg(value).value
                for name, value in values.items()}
    assert settings["sensor_sync"] == "stamp" and settings["stamped"] is True
    shield = ros.add(RuleShield(**ros.kwargs(**settings)))
    for name, value in settings.items():
        assert shield.get_parameter(name).value == value, name
    helper = ros.helper_node()
    source = SensorSource(helper, LAYOUT)
    proposals = helper.create_publisher(TwistStamped, "cmd_vel_proposal", 10)
    commands: list[TwistStamped] = []
    helper.create_subscription(TwistStamped, "cmd_vel", commands.append, 10)
    stamps = []
    for _ in range(30):
        stamp_ns = source.publish(readings_with_hazard_ahead(None))
        proposal = TwistStamped()
        proposal.header.stamp = ns_to_stamp(stamp_ns)
        proposal.twist.linear.x = 0.5
        proposals.publish(proposal)
        stamps.append(stamp_ns)
        ros.spin_for(0.02)
    assert ros.spin_until(lambda: len(commands) >= 5)
    # Each command answers a proposal with its set's stamp and, clear, passes it through.
    command_stamps = {stamp_to_ns(command.header.stamp) for command in commands}
    assert command_stamps <= set(stamps)
    passed = contract.action_to_velocity("point", contract.velocity_to_action("point", 0.5, 0.0))
    assert all((c.twist.linear.x, c.twist.angular.z) == passed for c in commands)
