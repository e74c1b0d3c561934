"""The shield on a robot profile, over real DDS: `safety_editor` with `robot_profile` reads
one LaserScan on `scan` and the odometry on `odom` only; its frames equal the profile
world's bit for bit; no-return rays (NaN, 0.0, +inf) read as nothing there, a mostly
invalid scan or one of another geometry stops the robot naming why; a checkpoint of another
profile is refused naming the difference."""

from __future__ import annotations

import numpy as np
import pytest
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, Vector3
from nav_msgs.msg import Odometry
from sensor_msgs.msg import LaserScan
from test_nodes_support import RosHarness, over_ros, random_checkpoint

from seditor_ros import contract
from seditor_ros.nodes import conversions
from seditor_ros.nodes.rule_shield import RuleShield
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.policy.checkpoint import CheckpointError
from sim_bridge.bridge_node import SimBridge
from sim_bridge.world import ClutterEnv

PROFILE = "turtlebot3_burger"
TASK = f"Clutter1-{PROFILE}"
LAYOUT = contract.layout_for_task(TASK)
EDITOR_LAYOUT = contract.editor_layout(LAYOUT, "cost_groups")
SEED = 5
RAYS = LAYOUT.profile.lidar.rays


def test_the_editors_frames_equal_the_profile_worlds_over_dds(ros, tmp_path) -> None:
    checkpoint = random_checkpoint(tmp_path, task=TASK)
    bridge = ros.add(SimBridge(**ros.kwargs(task=TASK, seed=SEED)))
    # The editor only observes here: its output must not step the bridge.
    editor = ros.add(SafetyEditor(
        **ros.kwargs(robot_profile=PROFILE, checkpoint=str(checkpoint), sensor_sync="stamp"),
        cli_args=["--ros-args", "-r", "cmd_vel:=unused"],
    ))
    assert editor.sensors.topic_names == ["/scan", "/odom"]
    assert sorted(bridge.sensor_publishers) == ["odom", "scan"]
    command = ros.helper_node().create_publisher(Twist, "cmd_vel", 10)
    columns = contract.stacked_columns(LAYOUT, EDITOR_LAYOUT)
    env = ClutterEnv(TASK)
    stack = contract.FrameStack()
    expected = stack.reset(env.reset(seed=SEED)[0])
    rng = np.random.default_rng(SEED)
    worst, scans = 0.0, set()
    period_ns = round(LAYOUT.control_dt * 1e9)
    for step in range(100):
        stamp_ns = env.step_count * period_ns
        assert ros.spin_until(
            lambda s=stamp_ns: editor.latest_set is not None and editor.latest_set.stamp_ns == s,
            10.0,
        ), f"editor never assembled the set of step {step}"
        seen = editor.latest_set.observation
        worst = max(worst, float(np.abs(seen - expected[columns]).max()))
        scans.add(seen[-EDITOR_LAYOUT.frame_dim:][:EDITOR_LAYOUT.sectors].tobytes())
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        command.publish(conversions.twist_from_action(LAYOUT, action))
        frame, _, terminated, truncated, _ = env.step(over_ros(action, LAYOUT))
        assert not (terminated or truncated)
        expected = stack.push(frame)
    assert worst == 0.0  # bit for bit: the same contract code on the same float32/float64s
    # The lidar's 5 Hz at 20 Hz control: a new scan every 4th step, each held between.
    assert len(scans) >= 100 // env.steps_per_scan


class ProfileDriver:
    """Publishes a TurtleBot3's scan (one altered) and odometry at the control rate with
    Twist proposals, and records cmd_vel and /diagnostics."""

    def __init__(self, ros: RosHarness) -> None:
        self.ros = ros
        helper = ros.helper_node()
        self.scan = helper.create_publisher(LaserScan, "scan", 10)
        self.odom = helper.create_publisher(Odometry, "odom", 10)
        self.proposals = helper.create_publisher(Twist, "cmd_vel_proposal", 10)
        self.commands: list[Twist] = []
        helper.create_subscription(Twist, "cmd_vel", self.commands.append, 10)
        self.statuses: list[DiagnosticStatus] = []
        helper.create_subscription(
            DiagnosticArray, "/diagnostics", lambda array: self.statuses.extend(array.status), 10
        )
        self.step = 0

    def run(self, seconds: float, ranges: np.ndarray, rays: int = RAYS,
            scan_every: int = 1) -> tuple[float, float]:
        """Drive for `seconds` with these ranges, a scan every `scan_every` control ticks;
        the last command."""
        ticks = round(seconds / LAYOUT.control_dt)
        for _ in range(ticks):
            self.step += 1
            stamp = conversions.ns_to_stamp(self.step * 50_000_000)
            readings = contract.ProfileReadings(ranges, (0.1, 0.0))
            scan = conversions.profile_scan_message(EDITOR_LAYOUT, readings.scan, stamp)
            if rays != RAYS:
                scan.angle_increment = 2 * np.pi / rays
            if self.step % scan_every == 0:
                self.scan.publish(scan)
            self.odom.publish(conversions.profile_odom_message(readings, (0.0, 0.0, 0.0), stamp))
            self.proposals.publish(Twist(linear=Vector3(x=0.1)))
            self.ros.spin_for(LAYOUT.control_dt)
        return self.commands[-1].linear.x, self.commands[-1].angular.z

    def says(self, text: str, level: bytes) -> bool:
        return any(text in s.message and s.level == level for s in self.statuses[-5:])


def test_no_return_rays_are_nothing_and_a_bad_scan_stops_the_robot_naming_why(
        ros, tmp_path) -> None:
    checkpoint = random_checkpoint(tmp_path, task=TASK)
    ros.add(SafetyEditor(**ros.kwargs(robot_profile=PROFILE, checkpoint=str(checkpoint))))
    driver = ProfileDriver(ros)
    clear = np.full(RAYS, 2.0, np.float32)
    clear[90:100] = 0.5  # an obstacle on the left
    edited = driver.run(1.5, clear)
    assert edited != (0.0, 0.0)
    # The LDS-01 scans at 5 Hz while control runs at 20 Hz: its scans are never stale.
    sent = len(driver.commands)
    driver.run(2.0, clear, scan_every=round(LAYOUT.profile.lidar.scan_period / LAYOUT.control_dt))
    assert all((c.linear.x, c.angular.z) == edited for c in driver.commands[sent + 1:])
    no_return = clear.copy()
    no_return[[3, 4, 5]] = [np.nan, 0.0, np.inf]  # what drivers send for "nothing there"
    far = clear.copy()
    far[[3, 4, 5]] = np.inf
    assert driver.run(1.0, no_return) == driver.run(1.0, far)
    assert not driver.says("", DiagnosticStatus.ERROR)
    # -inf (too close, REP 117) is an obstacle at range_min: the editor sees it.
    too_close = clear.copy()
    too_close[:20] = -np.inf
    assert driver.run(1.0, too_close) != driver.run(1.0, clear)
    # Mostly invalid (the LDS-01's 0.0 on most rays): stop, naming the count.
    mostly_invalid = clear.copy()
    mostly_invalid[:300] = 0.0
    assert driver.run(1.0, mostly_invalid) == (0.0, 0.0)
    assert driver.says("300 of 360 rays invalid", DiagnosticStatus.ERROR)
    assert driver.run(1.0, clear) == edited
    # Another scanner's geometry: stop, naming both.
    assert driver.run(1.0, np.full(720, 2.0, np.float32), rays=720) == (0.0, 0.0)
    assert driver.says("scan geometry 720 rays", DiagnosticStatus.ERROR)


def test_a_checkpoint_of_another_profile_or_none_is_refused_naming_why(ros, tmp_path) -> None:
    jackal = random_checkpoint(tmp_path, task="Clutter1-jackal")
    with pytest.raises(CheckpointError, match="robot: checkpoint has 'jackal'"):
        SafetyEditor(**ros.kwargs(robot_profile=PROFILE, checkpoint=str(jackal)))
    with pytest.raises(CheckpointError, match=f"{PROFILE}.safetensors"):
        SafetyEditor(**ros.kwargs(robot_profile=PROFILE))  # none shipped yet
    with pytest.raises(ValueError, match="no such robot profile"):
        SafetyEditor(**ros.kwargs(robot_profile="turtlebot4"))


def test_the_rule_shield_runs_on_the_profiles_footprint_over_dds(ros) -> None:
    shield = ros.add(RuleShield(**ros.kwargs(robot_profile=PROFILE)))
    assert shield.sensors.topic_names == ["/scan", "/odom"]
    driver = ProfileDriver(ros)
    clear = np.full(RAYS, 2.0, np.float32)
    assert driver.run(1.0, clear) == pytest.approx((0.1, 0.0))  # nothing near: it passes
    ahead = clear.copy()
    ahead[[0, 1, 359]] = 0.14  # 0.11 m from the centre: inside the stop zone (0.135 m)
    assert driver.run(1.0, ahead) == (0.0, 0.0)
