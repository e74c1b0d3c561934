"""MCAP recording (seditor_ros.recording) and a replay regression test on recorded data.

The recorder writes the bytes it received in the ROS 2 MCAP profile that rosbag2 and
Foxglove read. test/data/editor_replay.mcap is a recorded stamped lockstep run (sim_bridge
-> goal_planner -> safety_editor with the shipped checkpoint; made by
test/data/make_editor_replay.py): fed to a fresh safety_editor over DDS, its sensor
messages and proposals must give the recorded commands again, as Nav2 replays recorded
data through collision_monitor.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import TwistStamped
from mcap.reader import make_reader
from rclpy.serialization import deserialize_message, serialize_message
from test_nodes_support import RosHarness, random_readings

from seditor_ros import contract
from seditor_ros.assessment.metrics import EDIT_THRESHOLD
from seditor_ros.nodes import conversions
from seditor_ros.nodes.common import checkpoint_path
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.recording import (
    McapRecorder,
    RecordedMessage,
    checkpoint_digest,
    read_messages,
    read_metadata,
    recorded_topics,
    shield_topics,
)

LAYOUT = contract.layout_for_task("PointGoal1")
FIXTURE = Path(__file__).parent / "data" / "editor_replay.mcap"
REGENERATE = "if that is intended, run .venv/bin/python test/data/make_editor_replay.py"


def test_recorder_writes_what_it_received_in_the_ros2_profile(ros, tmp_path) -> None:
    path = tmp_path / "run.mcap"
    topics = shield_topics(LAYOUT)
    recorder = McapRecorder(path, topics, {"purpose": "test"}, **ros.kwargs())
    ros.executor.add_node(recorder)
    helper = ros.helper_node()
    publishers = {
        topic: helper.create_publisher(message_type, topic, 10)
        for topic, message_type in topics.items()
    }
    assert ros.spin_until(lambda: all(p.get_subscription_count() for p in publishers.values()))
    rng = np.random.default_rng(4)
    sent: dict[str, list] = {publisher.topic_name: [] for publisher in publishers.values()}
    published_scans = []
    started = time.time_ns()
    for step in range(3):
        stamp = conversions.ns_to_stamp(step * 20_000_000)
        readings = random_readings(LAYOUT, rng)
        messages = conversions.sensor_messages(LAYOUT, readings, (0.1 * step, -0.2, 0.3), stamp)
        messages["cmd_vel_proposal"] = _twist_stamped(stamp, 0.5, 1.0)
        messages["cmd_vel"] = _twist_stamped(stamp, 0.25, -1.0)
        messages["/diagnostics"] = DiagnosticArray(status=[DiagnosticStatus(
            level=DiagnosticStatus.WARN, name="safety_editor: command shield",
            message="fail-safe (zero velocity)", values=[KeyValue(key="edits", value=str(step))],
        )])
        for topic, message in messages.items():
            publishers[topic].publish(message)
            sent[publishers[topic].topic_name].append(message)
        published_scans.append(readings.ranges["hazards"])
    total = sum(len(messages) for messages in sent.values())
    assert ros.spin_until(lambda: sum(recorder.counts.values()) == total), recorder.counts
    finished = time.time_ns()
    ros.executor.remove_node(recorder)
    recorder.destroy_node()  # finishes the file

    with path.open("rb") as stream:
        reader = make_reader(stream)
        assert reader.get_header().profile == "ros2"
        summary = reader.get_summary()
    schemas = {schema.name: schema for schema in summary.schemas.values()}
    assert set(schemas) == {
        "sensor_msgs/msg/LaserScan", "sensor_msgs/msg/Imu", "nav_msgs/msg/Odometry",
        "sensor_msgs/msg/MagneticField", "geometry_msgs/msg/TwistStamped",
        "diagnostic_msgs/msg/DiagnosticArray",
    }  # one schema per type, shared by the three scan channels
    assert {schema.encoding for schema in schemas.values()} == {"ros2msg"}
    scan_schema = schemas["sensor_msgs/msg/LaserScan"].data.decode()
    assert scan_schema.startswith("# Single scan from a planar laser")
    assert "\nMSG: std_msgs/Header\n" in scan_schema and "\nMSG: builtin_interfaces/Time\n" in (
        scan_schema
    )
    assert {channel.message_encoding for channel in summary.channels.values()} == {"cdr"}
    assert recorded_topics(path) == {
        publishers[topic].topic_name: message_type for topic, message_type in topics.items()
    }
    assert read_metadata(path) == {"purpose": "test"}

    recorded = list(read_messages(path))
    for topic, messages in sent.items():
        # The bytes DDS carried, as ROS itself reads them (not compared byte for byte: the
        # CDR padding between fields is whatever the serializer left there).
        message_type = type(messages[0])
        assert [
            deserialize_message(m.data, message_type) for m in recorded if m.topic == topic
        ] == [_over_dds(message) for message in messages], topic
    assert all(started <= m.log_time_ns <= finished for m in recorded)
    # Decoded from the file's own schemas, as Foxglove would: the published values.
    scans = [m.message for m in recorded if m.topic == "/scan/hazards"]
    for scan, ranges in zip(scans, published_scans, strict=True):
        np.testing.assert_array_equal(np.array(scan.ranges, dtype=np.float32), ranges)
        assert scan.header.frame_id == "base_scan" and len(scan.ranges) == LAYOUT.rays
    odometry = next(m.message for m in recorded if m.topic == "/odom")
    assert odometry.pose.pose.position.y == -0.2 and odometry.child_frame_id == "base_link"
    diagnostics = [m.message.status[0] for m in recorded if m.topic == "/diagnostics"]
    assert [status.values[0].value for status in diagnostics] == ["0", "1", "2"]
    assert diagnostics[0].level == ord(DiagnosticStatus.WARN)  # a byte, decoded as an int


def test_the_editor_replayed_on_a_recorded_run_publishes_the_recorded_commands(ros) -> None:
    metadata = read_metadata(FIXTURE)
    checkpoint = checkpoint_path("", metadata["task"])
    assert checkpoint_digest(checkpoint) == metadata["checkpoint_sha256"], (
        f"{checkpoint} is not the checkpoint {FIXTURE.name} was recorded with; {REGENERATE}"
    )
    recording = list(read_messages(FIXTURE))
    pairs = _answered(recording)
    assert len(pairs) == sum(m.topic == "/cmd_vel_proposal" for m in recording) > 150
    proposals = np.array([_twist(proposal) for proposal, _ in pairs])
    commands = np.array([_twist(command) for _, command in pairs])
    # The recorded commands are edits: neither fail-safe zeros nor the proposals throughout.
    edits = np.abs(_actions(commands) - _actions(proposals)).max(axis=1)
    assert (edits > EDIT_THRESHOLD).sum() >= 15  # changed near the hazards
    assert (edits < 1e-6).sum() >= 100  # left alone in the clear
    assert (np.abs(commands).max(axis=1) > 0.05).mean() > 0.9
    replayed_stamps, replayed = _replay(ros, FIXTURE, checkpoint)
    assert replayed_stamps == [_stamp_ns(proposal) for proposal, _ in pairs]
    for step, (new, old) in enumerate(zip(replayed, commands, strict=True)):
        # 1e-5: a few float32 roundings of the policy on another CPU's kernels, x 3 rad/s.
        np.testing.assert_allclose(
            new, old, rtol=0, atol=1e-5,
            err_msg=f"command {step} differs from the recording; {REGENERATE}",
        )


def test_the_replay_tells_another_editor_apart(ros, checkpoint) -> None:
    """The comparison above can fail: another checkpoint edits the same run differently."""
    commands = np.array([_twist(command) for _, command in _answered(list(read_messages(FIXTURE)))])
    _, replayed = _replay(ros, FIXTURE, checkpoint)
    assert np.abs(np.array(replayed) - commands).max() > 0.1


def _replay(ros: RosHarness, path: Path, checkpoint: Path) -> tuple[list[int], list[np.ndarray]]:
    """Publish the recorded messages of every topic a fresh safety_editor (with `checkpoint`
    and the recorded parameters) subscribes to, in recorded order, waiting for its answer
    after each proposal: the (stamps, twists) of the answers."""
    parameters = json.loads(read_metadata(path)["editor_parameters"])
    editor = ros.add(SafetyEditor(**ros.kwargs(**parameters, checkpoint=str(checkpoint))))
    helper = ros.helper_node("replay")
    inputs = {subscription.topic_name for subscription in editor.subscriptions}
    publishers = {
        topic: helper.create_publisher(message_type, topic, 10)
        for topic, message_type in recorded_topics(path).items() if topic in inputs
    }
    received: list[TwistStamped] = []
    listener = helper.create_subscription(TwistStamped, "cmd_vel", received.append, 10)
    assert ros.spin_until(
        lambda: listener.get_publisher_count()
        and all(p.get_subscription_count() for p in publishers.values())
    )
    stamps, answers = [], []
    for message in read_messages(path):
        if message.topic not in publishers:
            continue
        before = len(received)
        publishers[message.topic].publish(message.data)  # the recorded bytes
        if message.topic == "/cmd_vel_proposal":
            stamp = _stamp_ns(message.message)

            def answer(before: int = before, stamp: int = stamp) -> TwistStamped | None:
                return next((c for c in received[before:] if _stamp_ns(c) == stamp), None)

            assert ros.spin_until(lambda: answer() is not None), (
                f"no command answered proposal {len(answers)}"
            )
            stamps.append(stamp)
            answers.append(_twist(answer()))
    return stamps, answers


def _answered(recording: list[RecordedMessage]) -> list[tuple[TwistStamped, TwistStamped]]:
    """(proposal, command) of every recorded proposal and the command that answered it: the
    next one with its stamp (the timer's fail-safe zeros carry wall time)."""
    waiting, pairs = [], []
    for message in recording:
        if message.topic == "/cmd_vel_proposal":
            waiting.append(message.message)
        elif message.topic == "/cmd_vel" and waiting and (
            _stamp_ns(message.message) == _stamp_ns(waiting[0])
        ):
            pairs.append((waiting.pop(0), message.message))
    return pairs


def _actions(twists: np.ndarray) -> np.ndarray:
    """Normalized actions of (N, 6) twists."""
    return np.array([
        contract.velocity_to_action(LAYOUT.robot, linear_x, angular_z)
        for linear_x, angular_z in twists[:, [0, 5]]
    ])


def _twist(message: TwistStamped) -> np.ndarray:
    """linear xyz, angular xyz of a TwistStamped (a ROS message or a decoded one)."""
    twist = message.twist
    return np.array([twist.linear.x, twist.linear.y, twist.linear.z,
                     twist.angular.x, twist.angular.y, twist.angular.z])


def _stamp_ns(message: TwistStamped) -> int:
    return conversions.stamp_to_ns(message.header.stamp)


def _twist_stamped(stamp: Time, forward: float, turn: float) -> TwistStamped:
    message = TwistStamped()
    message.header.stamp, message.header.frame_id = stamp, "base_link"
    message.twist.linear.x, message.twist.angular.z = forward, turn
    return message


def _over_dds(message: Any) -> Any:
    """The message as a subscriber gets it (float32 fields rounded)."""
    return deserialize_message(serialize_message(message), type(message))
