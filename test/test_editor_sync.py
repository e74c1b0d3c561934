"""sensor_sync `latest` over real DDS, as on a real robot: every sensor on its own clock and
rate, so stamps never match; frames are built at the control rate from the newest message
of each topic; a topic that stops fails safe, naming it, and editing recovers."""

from __future__ import annotations

import itertools

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, Vector3
from test_nodes_support import RosHarness, random_readings

from seditor_ros import contract
from seditor_ros.nodes.conversions import ns_to_stamp, sensor_messages, sensor_topic_types
from seditor_ros.nodes.goal_planner import GoalPlanner
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.nodes.sensor_inputs import SensorSet
from seditor_ros.nodes.utility_maker import UtilityMaker
from sim_bridge.bridge_node import SimBridge

LAYOUT = contract.layout_for_task("PointGoal1")
EDITOR_LAYOUT = contract.editor_layout(LAYOUT, "cost_groups")
IMU_TOPICS = ("imu", "odom", "magnetic_field")
SCAN_TOPICS = tuple(f"scan/{group}" for group in LAYOUT.groups)


def test_realtime_bridge_with_latest_sync_is_edited_not_failing_safe(ros, checkpoint) -> None:
    bridge = ros.add(SimBridge(**ros.kwargs(mode="realtime", seed=3)))
    ros.add(UtilityMaker(**ros.kwargs(checkpoint=str(checkpoint))))  # node defaults: latest
    editor = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint))))
    commands: list[Twist] = []
    ros.helper_node().create_subscription(Twist, "cmd_vel", commands.append, 10)
    assert ros.spin_until(lambda: editor.status.edits >= 50, 30.0), editor.failsafe.causes
    _, _, delta = editor.status.last_edit
    assert np.abs(delta).max() > 0  # the editor changed the proposal
    assert ros.spin_until(lambda: commands and _velocity(commands[-1]) != (0.0, 0.0), 5.0)
    assert bridge.env.step_count > 10 or bridge.episode > 0  # the world ran in real time
    assert not editor.failsafe.causes, [cause.text for cause in editor.failsafe.causes]


class UnsyncedSensors:
    """A robot's drivers: IMU, odometry and magnetometer at 100 Hz on one clock, the lidars
    at 25 Hz on another (stamps offset by 7 ms), each message with fresh readings."""

    def __init__(self, ros: RosHarness) -> None:
        self.node = ros.helper_node("unsynced_drivers")
        self.publishers = {
            name: self.node.create_publisher(message_type, name, 10)
            for name, message_type in sensor_topic_types(LAYOUT).items()
        }
        self.rng = np.random.default_rng(8)
        self.stopped: set[str] = set()
        self.published: dict[str, list] = {name: [] for name in self.publishers}
        self.imu_ticks = self.scan_ticks = 0
        self.node.create_timer(0.01, self.publish_imu)
        self.node.create_timer(0.04, self.publish_scans)

    def publish_imu(self) -> None:
        self.imu_ticks += 1
        self._publish(IMU_TOPICS, 1_000_000 + self.imu_ticks * 10_000_000)

    def publish_scans(self) -> None:
        self.scan_ticks += 1
        self._publish(SCAN_TOPICS, 7_000_000 + self.scan_ticks * 40_000_000)

    def _publish(self, topics: tuple[str, ...], stamp_ns: int) -> None:
        readings = random_readings(LAYOUT, self.rng)
        messages = sensor_messages(LAYOUT, readings, (0.0, 0.0, 0.0), ns_to_stamp(stamp_ns))
        for name in topics:
            if name not in self.stopped:
                self.publishers[name].publish(messages[name])
                self.published[name].append(readings)


def test_unsynced_sensors_are_edited_at_the_control_rate_and_a_stopped_topic_fails_safe(
    ros, checkpoint
) -> None:
    editor = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint))))
    assert editor.sensors.timer.timer_period_ns == 20_000_000  # PointGoal1's 50 Hz
    sets: list[SensorSet] = []
    on_set = editor.sensors.on_set
    editor.sensors.on_set = lambda sensor_set: (sets.append(sensor_set), on_set(sensor_set))
    drivers = UnsyncedSensors(ros)
    proposals = drivers.node.create_publisher(Twist, "cmd_vel_proposal", 10)
    drivers.node.create_timer(
        0.02, lambda: proposals.publish(Twist(linear=Vector3(x=0.5), angular=Vector3(z=0.6)))
    )
    commands: list[Twist] = []
    drivers.node.create_subscription(Twist, "cmd_vel", commands.append, 10)
    statuses: list[DiagnosticStatus] = []
    drivers.node.create_subscription(
        DiagnosticArray, "/diagnostics", lambda array: statuses.extend(array.status), 10
    )

    def editing() -> bool:
        moving = bool(commands) and _velocity(commands[-1]) != (0.0, 0.0)
        return moving and not editor.failsafe.causes

    assert ros.spin_until(
        lambda: editing() and editor.status.edits >= 10, 10.0
    ), editor.failsafe.causes
    sets.clear()
    ros.spin_for(1.0)
    # One frame per control tick, not per message (the IMU sends 100 a second): a 50 Hz
    # timer fires at most 50 times a second, and each set pushes exactly one frame.
    assert 5 <= len(sets) <= 52
    dim = EDITOR_LAYOUT.frame_dim
    for previous, current in itertools.pairwise(sets):
        assert not current.new_episode
        np.testing.assert_array_equal(current.observation[: -dim], previous.observation[dim:])
    # Zero-order hold: the newest frame is made of the newest readings received per topic.
    newest = sets[-1].observation[-dim:]
    accelerations = {
        tuple(np.float32(r.accelerometer)) for r in drivers.published["imu"]
    }
    hazard_lidars = {
        tuple(np.exp(-r.ranges["hazards"])) for r in drivers.published["scan/hazards"]
    }
    assert tuple(newest[:3]) in accelerations
    assert tuple(newest[EDITOR_LAYOUT.group_slice("hazards")]) in hazard_lidars

    drivers.stopped.add("imu")  # the IMU driver dies
    assert ros.spin_until(
        lambda: commands and _velocity(commands[-1]) == (0.0, 0.0)
        and any("older than 0.25 s on /imu" in s.message and s.level == DiagnosticStatus.STALE
                for s in statuses[-3:]),
        5.0,
    ), [s.message for s in statuses[-3:]]
    ros.spin_for(0.3)
    assert all(_velocity(command) == (0.0, 0.0) for command in commands[-3:])
    sets.clear()
    drivers.stopped.clear()  # and comes back: editing resumes on a restarted stack
    assert ros.spin_until(editing, 5.0), editor.failsafe.causes
    assert sets[0].new_episode
    assert ros.spin_until(
        lambda: statuses and statuses[-1].level == DiagnosticStatus.OK, 5.0
    )


def test_control_rate_defaults_to_the_trained_rate_and_can_be_set(ros, checkpoint) -> None:
    car = ros.add(GoalPlanner(**ros.kwargs(task="CarGoal1")))
    assert car.proposals.sensors.timer.timer_period_ns == 40_000_000  # CAR trains at 25 Hz
    slow = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), control_rate=10.0)))
    assert slow.sensors.timer.timer_period_ns == 100_000_000
    lockstep = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), sensor_sync="stamp")))
    assert lockstep.sensors.timer is None  # stamp: one frame per complete set, no timer


def _velocity(twist: Twist) -> tuple[float, float]:
    return twist.linear.x, twist.angular.z
