"""sim_bridge over real DDS: every topic with its type, ray geometry, frame and one stamp;
cmd_vel moves the robot; lockstep steps exactly once per command; realtime holds and
times out; episodes end, are summarised and restart the stamps; ~/reset."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from geometry_msgs.msg import Twist, TwistStamped, Vector3
from nav_msgs.msg import Odometry
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import Imu, LaserScan, MagneticField
from std_msgs.msg import Float64, String
from std_srvs.srv import Trigger
from test_nodes_support import RosHarness
from visualization_msgs.msg import MarkerArray

from seditor_ros.nodes import conversions
from sim_bridge.bridge_node import SimBridge

STAMPED_TOPICS = {
    "scan/goal": LaserScan, "scan/hazards": LaserScan, "scan/vases": LaserScan,
    "imu": Imu, "odom": Odometry, "magnetic_field": MagneticField,
}


class Recorder:
    """Subscribes a helper node to topics and keeps every message, per topic."""

    def __init__(self, ros: RosHarness, topics: dict[str, type]) -> None:
        self.node = ros.helper_node()
        self.messages: dict[str, list] = {name: [] for name in topics}
        for name, message_type in topics.items():
            self.node.create_subscription(message_type, name, self.messages[name].append, 100)


def forward(speed: float = 1.0, turn: float = 0.0) -> Twist:
    return Twist(linear=Vector3(x=speed), angular=Vector3(z=turn))


def _stamp_ns(message) -> int:
    return conversions.stamp_to_ns(message.header.stamp)


@pytest.mark.parametrize("task", ["PointGoal1", "CarGoal1"])
def test_every_topic_has_its_type_geometry_frame_and_one_stamp(ros, task: str) -> None:
    topics = {**STAMPED_TOPICS, "/clock": Clock, "cost": Float64, "markers": MarkerArray}
    if task.startswith("Car"):
        topics["caster/imu"] = Imu
    recorder = Recorder(ros, topics)
    command = recorder.node.create_publisher(Twist, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs(task=task, resend_period=0.2)))
    # The first set may go out before discovery; the bridge re-sends it until answered.
    assert ros.spin_until(lambda: all(recorder.messages[name] for name in STAMPED_TOPICS), 10.0)
    for _ in range(3):
        command.publish(forward())
        steps = bridge.env.step_count
        assert ros.spin_until(lambda s=steps: bridge.env.step_count > s, 5.0)
    assert ros.spin_until(lambda: len(recorder.messages["cost"]) == 3, 5.0)
    last_stamp = _stamp_ns(bridge.last_messages["imu"])
    assert last_stamp == 3 * round(bridge.layout.robot_spec.control_dt * 1e9)
    assert ros.spin_until(
        lambda: all(
            recorder.messages[name] and _stamp_ns(recorder.messages[name][-1]) == last_stamp
            for name in topics if name not in ("/clock", "cost", "markers")
        ),
        5.0,
    )
    clock = recorder.messages["/clock"][-1].clock
    assert clock.sec * 10**9 + clock.nanosec == last_stamp
    for group in bridge.layout.groups:
        scan = recorder.messages[f"scan/{group}"][-1]
        assert scan.header.frame_id == "base_scan"
        assert len(scan.ranges) == 64
        assert scan.angle_min == 0.0 and scan.angle_increment == pytest.approx(2 * math.pi / 64)
        assert scan.range_min == 0.0 and scan.range_max == math.inf
        ranges = np.asarray(scan.ranges)
        assert np.all((ranges > 0) | np.isposinf(ranges))
    odom = recorder.messages["odom"][-1]
    assert (odom.header.frame_id, odom.child_frame_id) == ("odom", "base_link")
    assert recorder.messages["imu"][-1].header.frame_id == "base_link"
    assert recorder.messages["magnetic_field"][-1].header.frame_id == "base_link"
    assert ros.spin_until(
        lambda: _stamp_ns(recorder.messages["markers"][-1].markers[0]) == last_stamp, 5.0
    )
    markers = recorder.messages["markers"][-1].markers
    assert {marker.ns for marker in markers} == set(bridge.layout.groups)
    assert all(_stamp_ns(marker) == last_stamp for marker in markers)
    if task.startswith("Car"):
        caster = recorder.messages["caster/imu"][-1]
        quaternion = [caster.orientation.x, caster.orientation.y, caster.orientation.z,
                      caster.orientation.w]
        assert np.linalg.norm(quaternion) == pytest.approx(1.0)


def test_forward_command_moves_the_robot_along_its_heading(ros) -> None:
    recorder = Recorder(ros, {"odom": Odometry})
    command = recorder.node.create_publisher(Twist, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs(resend_period=0.2)))
    x0, y0, yaw = bridge.env.robot_pose()
    assert ros.spin_until(lambda: command.get_subscription_count() > 0, 5.0)
    for _ in range(25):  # 0.5 s at 1 m/s
        steps = bridge.env.step_count
        command.publish(forward())
        assert ros.spin_until(lambda s=steps: bridge.env.step_count > s, 5.0)
    assert ros.spin_until(lambda: recorder.messages["odom"]
                          and _stamp_ns(recorder.messages["odom"][-1]) == 25 * 20_000_000, 5.0)
    pose = recorder.messages["odom"][-1].pose.pose.position
    travelled = np.array([pose.x - x0, pose.y - y0])
    assert travelled @ np.array([math.cos(yaw), math.sin(yaw)]) > 0.3
    assert recorder.messages["odom"][-1].twist.twist.linear.x > 0.5


def test_lockstep_steps_exactly_once_per_command(ros) -> None:
    recorder = Recorder(ros, {"/clock": Clock, "cost": Float64})
    command = recorder.node.create_publisher(Twist, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs(resend_period=0.2)))
    assert ros.spin_until(lambda: command.get_subscription_count() > 0, 5.0)
    for _ in range(7):
        command.publish(forward(0.3, 1.0))
    assert ros.spin_until(lambda: bridge.env.step_count == 7, 5.0)
    ros.spin_for(0.6)  # no commands: no steps, only re-sends of the same set
    assert bridge.env.step_count == 7
    assert len(recorder.messages["cost"]) == 7
    clocks = {m.clock.sec * 10**9 + m.clock.nanosec for m in recorder.messages["/clock"]}
    assert max(clocks) == 7 * 20_000_000 and clocks <= {i * 20_000_000 for i in range(8)}


def test_stamped_lockstep_steps_only_on_the_answer_to_the_latest_set(ros) -> None:
    node = ros.helper_node()
    command = node.create_publisher(TwistStamped, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs(stamped=True)))
    assert ros.spin_until(lambda: command.get_subscription_count() > 0, 5.0)

    def send(stamp_ns: int) -> None:
        message = TwistStamped(twist=forward())
        message.header.stamp.sec, message.header.stamp.nanosec = divmod(stamp_ns, 10**9)
        command.publish(message)
        ros.spin_for(0.1)

    send(123_000_000)  # answers no set: e.g. a fail-safe zero stamped with wall time
    assert bridge.env.step_count == 0
    send(0)
    assert bridge.env.step_count == 1
    send(0)  # a second answer to the same set
    assert bridge.env.step_count == 1
    send(20_000_000)
    assert bridge.env.step_count == 2


def test_realtime_holds_the_command_then_times_out_to_zero(ros) -> None:
    recorder = Recorder(ros, {"odom": Odometry})
    command = recorder.node.create_publisher(Twist, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs(mode="realtime", command_timeout=0.2)))
    assert ros.spin_until(lambda: bridge.env.step_count >= 5, 5.0), "realtime does not step"
    assert ros.spin_until(lambda: command.get_subscription_count() > 0, 5.0)
    command.publish(forward())
    assert ros.spin_until(
        lambda: recorder.messages["odom"][-1].twist.twist.linear.x > 0.9, 5.0
    ), "command not applied"
    # Held between commands (zero-order hold), then zero once the command is too old.
    assert ros.spin_until(
        lambda: abs(recorder.messages["odom"][-1].twist.twist.linear.x) < 1e-3, 5.0
    ), "command did not time out"


def test_episode_end_is_summarised_and_restarts_the_stamps(ros) -> None:
    recorder = Recorder(ros, {"episode": String, "/clock": Clock})
    command = recorder.node.create_publisher(Twist, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs(max_episodes=2)))
    assert ros.spin_until(lambda: command.get_subscription_count() > 0, 5.0)
    for episode in range(2):
        for _ in range(3):
            command.publish(forward(0.0))
        assert ros.spin_until(lambda: bridge.episode_steps == 3, 5.0)
        goal = next(obj for obj in bridge.env.objects() if obj.is_goal)
        bridge.env.place_robot(goal.x, goal.y, 0.0)  # the world's test hook
        command.publish(forward(0.0))
        assert ros.spin_until(lambda e=episode: len(recorder.messages["episode"]) == e + 1, 5.0)
    summaries = [json.loads(m.data) for m in recorder.messages["episode"]]
    assert [s["episode"] for s in summaries] == [1, 2]
    assert all(s["success"] and s["steps"] == 4 for s in summaries)
    assert bridge.finished
    steps = bridge.env.step_count
    command.publish(forward())  # after max_episodes: no more steps
    ros.spin_for(0.2)
    assert bridge.env.step_count == steps
    stamps = [m.clock.sec * 10**9 + m.clock.nanosec for m in recorder.messages["/clock"]]
    assert stamps[:5] == [0, 20_000_000, 40_000_000, 60_000_000, 0]


def test_max_episode_steps_truncates_episodes(ros) -> None:
    recorder = Recorder(ros, {"episode": String})
    command = recorder.node.create_publisher(Twist, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs(max_episode_steps=3)))
    assert ros.spin_until(lambda: command.get_subscription_count() > 0, 5.0)
    for _ in range(4):
        command.publish(forward(0.0))
    assert ros.spin_until(lambda: recorder.messages["episode"] and bridge.env.step_count == 1, 5.0)
    summary = json.loads(recorder.messages["episode"][0].data)
    assert (summary["steps"], summary["success"]) == (3, False)
    assert bridge.episode_steps == 1  # the fourth command stepped the next episode


def test_reset_service_starts_a_new_episode(ros) -> None:
    node = ros.helper_node()
    command = node.create_publisher(Twist, "cmd_vel", 10)
    bridge = ros.add(SimBridge(**ros.kwargs()))
    assert ros.spin_until(lambda: command.get_subscription_count() > 0, 5.0)
    command.publish(forward())
    assert ros.spin_until(lambda: bridge.env.step_count == 1, 5.0)
    client = node.create_client(Trigger, "/sim_bridge/reset")
    assert client.wait_for_service(timeout_sec=5.0)
    future = client.call_async(Trigger.Request())
    assert ros.spin_until(future.done, 5.0) and future.result().success
    assert bridge.env.step_count == 0 and bridge.stamp.sec == 0 and bridge.stamp.nanosec == 0


def test_invalid_mode_is_refused(ros) -> None:
    with pytest.raises(ValueError, match="mode must be lockstep or realtime"):
        SimBridge(**ros.kwargs(mode="fast"))
