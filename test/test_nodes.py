"""Message conversions, sensor-set assembly by stamp, and utility_maker over real DDS."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import TwistStamped
from test_nodes_support import RosHarness, SensorSource, random_checkpoint, random_readings

from seditor_ros import contract
from seditor_ros.nodes import conversions
from seditor_ros.nodes.sensor_inputs import (
    LatestSensorSampler,
    SensorSetAssembler,
    SensorSetError,
)
from seditor_ros.nodes.utility_maker import UtilityMaker
from seditor_ros.policy.inference import ShieldPolicy


@pytest.mark.parametrize("task", ["PointGoal1", "CarButton2", "PointPush1"])
def test_messages_carry_readings_bit_for_bit(task: str) -> None:
    """readings -> bridge messages -> serialised -> unpacked -> frame == the env's frame."""
    from rclpy.serialization import deserialize_message, serialize_message

    layout = contract.layout_for_task(task)
    readings = random_readings(layout, np.random.default_rng(4))
    stamp = conversions.ns_to_stamp(7)
    messages = conversions.sensor_messages(layout, readings, (1.0, 2.0, 0.3), stamp)
    fields = {}
    for topic in conversions.sensor_topics(layout):
        wire = deserialize_message(serialize_message(messages[topic.name]), topic.message_type)
        fields.update(topic.unpack(wire))
    received = conversions.readings_from_fields(layout.groups, fields)
    np.testing.assert_array_equal(
        contract.frame_from_readings(layout, received),
        contract.frame_from_readings(layout, readings),
    )


def test_twist_round_trip_keeps_float32_actions_exact() -> None:
    rng = np.random.default_rng(0)
    for robot in ("point", "car"):
        actions = rng.uniform(-1, 1, (1000, 2)).astype(np.float32)
        for action in actions:
            twist = conversions.twist_from_action(robot, action)
            np.testing.assert_array_equal(conversions.action_from_twist(robot, twist), action)


LAYOUT = contract.layout_for_task("PointGoal1")
TOPICS = [topic.name for topic in conversions.sensor_topics(LAYOUT)]


def _fields(readings: contract.SensorReadings) -> dict[str, dict[str, np.ndarray]]:
    stamp = conversions.ns_to_stamp(0)
    messages = conversions.sensor_messages(LAYOUT, readings, (0.0, 0.0, 0.0), stamp)
    topics = conversions.sensor_topics(LAYOUT)
    return {topic.name: topic.unpack(messages[topic.name]) for topic in topics}


def test_sets_are_assembled_by_stamp_whatever_the_arrival_order() -> None:
    assembler = SensorSetAssembler(LAYOUT, TOPICS)
    rng = np.random.default_rng(0)
    first, second = (_fields(random_readings(LAYOUT, rng)) for _ in range(2))
    completed = []
    # Set 2's messages interleave with set 1's; DDS keeps each topic's order only.
    events = [name for name in TOPICS for _ in range(2)]
    rng.shuffle(events)
    seen: set[str] = set()
    for name in events:
        stamp = 2 if name in seen else 1
        seen.add(name)
        result = assembler.add(name, stamp, (first if stamp == 1 else second)[name], now=0.0)
        if result is not None:
            completed.append(result)
    assert [s.stamp_ns for s in completed] == [1, 2]
    assert not completed[1].new_episode


def test_a_set_that_lost_a_message_is_dropped_when_a_later_one_completes() -> None:
    assembler = SensorSetAssembler(LAYOUT, TOPICS)
    fields = _fields(random_readings(LAYOUT, np.random.default_rng(5)))
    for name in TOPICS[1:]:  # set 1 lost its first topic's message (best effort)
        assert assembler.add(name, 1, fields[name], now=0.0) is None
    results = [assembler.add(name, 2, fields[name], now=0.0) for name in TOPICS]
    assert results[-1].stamp_ns == 2
    assert assembler.add(TOPICS[0], 1, fields[TOPICS[0]], now=0.0) is None  # never completes


def test_stack_advances_once_per_set_and_restarts_with_the_episode() -> None:
    assembler = SensorSetAssembler(LAYOUT, TOPICS)
    rng = np.random.default_rng(1)
    stack = contract.FrameStack()

    def feed(stamp: int, readings: contract.SensorReadings):
        result = None
        for name, fields in _fields(readings).items():
            result = assembler.add(name, stamp, fields, now=0.0)
        return result

    readings = [random_readings(LAYOUT, rng) for _ in range(4)]
    frames = [contract.frame_from_readings(LAYOUT, r) for r in readings]
    one = feed(0, readings[0])
    assert one.new_episode and np.array_equal(one.observation, stack.reset(frames[0]))
    two = feed(20, readings[1])
    assert not two.new_episode and np.array_equal(two.observation, stack.push(frames[1]))
    again = feed(20, readings[1])  # re-sent: no advance
    assert again.duplicate and np.array_equal(again.observation, two.observation)
    restarted = feed(0, readings[2])  # stamp went back: a new episode
    assert restarted.new_episode and np.array_equal(restarted.observation, stack.reset(frames[2]))
    reset_at_zero = feed(0, readings[3])  # same stamp, different world: reset before a step
    assert reset_at_zero.new_episode and not reset_at_zero.duplicate


def test_an_invalid_set_is_refused_with_the_contract_message() -> None:
    assembler = SensorSetAssembler(LAYOUT, TOPICS)
    fields = _fields(random_readings(LAYOUT, np.random.default_rng(2)))
    fields["scan/vases"] = {"scan/vases": np.full(65, np.inf, dtype=np.float32)}
    with pytest.raises(SensorSetError, match="lidar vases: expected 64 rays, got 65"):
        for name in TOPICS:
            assembler.add(name, 5, fields[name], now=0.0)


def _frame_of(parts: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
    merged = {key: value for part in parts.values() for key, value in part.items()}
    return contract.frame_from_readings(
        LAYOUT, conversions.readings_from_fields(LAYOUT.groups, merged)
    )


def test_latest_sync_holds_the_newest_message_of_each_topic_and_stacks_once_per_tick() -> None:
    """Stamps never match (each topic its own clock), rates differ: every sample() is one
    frame of the newest messages, however many arrived in between."""
    sampler = LatestSensorSampler(LAYOUT, TOPICS, timeout=0.25)
    rng = np.random.default_rng(6)
    held = _fields(random_readings(LAYOUT, rng))
    assert sampler.sample(now=0.0) is None  # nothing yet
    results = [
        sampler.add(name, 1000 + 7 * index, held[name], now=0.0)
        for index, name in enumerate(TOPICS)
    ]
    first = results[-1]  # the moment every topic is there, a set at once: a new stack
    assert all(result is None for result in results[:-1])
    stack = contract.FrameStack()
    assert first.new_episode and np.array_equal(first.observation, stack.reset(_frame_of(held)))
    assert first.stamp_ns == 1000 + 7 * (len(TOPICS) - 1)  # the stamp that arrived last
    for tick in range(1, 4):
        for burst in range(3):  # IMU faster than the control rate, lidar slower
            fields = _fields(random_readings(LAYOUT, rng))
            held["imu"] = fields["imu"]
            stamp = 2000 + 10 * (3 * tick + burst)
            assert sampler.add("imu", stamp, fields["imu"], now=0.01) is None
        sensor_set = sampler.sample(now=0.02 * tick)
        assert not sensor_set.new_episode
        np.testing.assert_array_equal(sensor_set.observation, stack.push(_frame_of(held)))
    held_frame = sampler.sample(now=0.1)  # no new message: the same frame again (held)
    np.testing.assert_array_equal(held_frame.observation, stack.push(_frame_of(held)))


def test_latest_sync_restarts_the_stack_after_a_gap_or_when_time_goes_back() -> None:
    sampler = LatestSensorSampler(LAYOUT, TOPICS, timeout=0.25)
    fields = _fields(random_readings(LAYOUT, np.random.default_rng(7)))
    for name in TOPICS:
        sampler.add(name, 100, fields[name], now=0.0)
    assert not sampler.sample(now=0.1).new_episode
    assert sampler.sample(now=0.3) is None  # every topic stale: no frame
    assert sampler.missing_and_stale(0.3, 0.25) == ([], TOPICS)
    results = [sampler.add(name, 200, fields[name], now=0.3) for name in TOPICS]
    assert results[-1].new_episode  # fresh again: resumes at once, on a new stack
    assert not sampler.sample(now=0.32).new_episode
    assert sampler.add("imu", 0, fields["imu"], now=0.33) is None  # a sim reset: at the tick
    restarted = sampler.sample(now=0.34)
    assert restarted.new_episode and restarted.stamp_ns == 0
    bad = {"scan/goal": np.full(63, np.inf, dtype=np.float32)}
    sampler.add("scan/goal", 20, bad, now=0.35)
    with pytest.raises(SensorSetError, match="lidar goal: expected 64 rays, got 63"):
        sampler.sample(now=0.36)
    with pytest.raises(SensorSetError):  # while restarting, each message tries at once
        sampler.add("imu", 20, fields["imu"], now=0.37)
    assert sampler.add("scan/goal", 40, fields["scan/goal"], now=0.38).new_episode


def test_utility_maker_proposes_once_per_set_stamped_with_it(tmp_path) -> None:
    ros = RosHarness()
    try:
        checkpoint = random_checkpoint(tmp_path)
        ros.add(UtilityMaker(
            **ros.kwargs(checkpoint=str(checkpoint), stamped=True, sensor_sync="stamp")
        ))
        helper = ros.helper_node()
        source = SensorSource(helper, LAYOUT)
        proposals: list[TwistStamped] = []
        helper.create_subscription(TwistStamped, "cmd_vel_proposal", proposals.append, 100)
        assert ros.spin_until(lambda: helper.count_subscribers("scan/goal") > 0, 5.0)
        policy = ShieldPolicy.load(checkpoint)
        stack = contract.FrameStack()
        rng = np.random.default_rng(3)
        source.publish(random_readings(LAYOUT, rng), skip=("odom",))  # incomplete: no proposal
        for step in range(1, 6):
            readings = random_readings(LAYOUT, rng)
            frame = contract.frame_from_readings(LAYOUT, readings)
            observation = stack.reset(frame) if step == 1 else stack.push(frame)
            stamp = source.publish(readings)
            assert ros.spin_until(lambda n=step: len(proposals) == n, 5.0)
            assert conversions.stamp_to_ns(proposals[-1].header.stamp) == stamp
            np.testing.assert_array_equal(
                conversions.action_from_twist("point", proposals[-1].twist),
                policy.propose(observation),
            )
        ros.spin_for(0.2)
        assert len(proposals) == 5
    finally:
        ros.close()
