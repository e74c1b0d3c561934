"""Sensor topics -> stacked observations, shared by utility_maker and safety_editor.

DDS orders messages per topic, never across topics, so a sensor set is assembled by
header stamp: it is complete when every topic has delivered a message with that stamp.
Each complete set advances the frame stack exactly once. The stack restarts when the
stamp goes backwards (the bridge's sim time restarts at 0 with every episode, as
Gazebo's does on reset) or when a set with an already-seen stamp carries a different
frame; the same set published again (the bridge re-sends in lockstep) is a duplicate
and does not advance the stack.
"""

from __future__ import annotations

import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from nav_msgs.msg import Odometry
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data
from sensor_msgs.msg import Imu, LaserScan, MagneticField

from seditor_ros import contract
from seditor_ros.nodes import conversions


@dataclass(frozen=True)
class SensorTopic:
    name: str
    message_type: type
    unpack: Callable[[Any], dict[str, np.ndarray]]


def sensor_topics(layout: contract.ObservationLayout) -> list[SensorTopic]:
    """The topics (default names, remappable) whose messages make one observation frame."""
    topics = [
        SensorTopic(f"scan/{group}", LaserScan, _scan_unpacker(group)) for group in layout.groups
    ]
    topics += [
        SensorTopic("imu", Imu, conversions.imu_fields),
        SensorTopic("odom", Odometry, conversions.odom_fields),
        SensorTopic("magnetic_field", MagneticField, conversions.magnetic_field_fields),
    ]
    if "caster_rotation" in dict(layout.sensors):
        topics.append(SensorTopic("caster/imu", Imu, conversions.caster_imu_fields))
    return topics


def _scan_unpacker(group: str) -> Callable[[LaserScan], dict[str, np.ndarray]]:
    return lambda message: {f"scan/{group}": conversions.scan_ranges(message)}


@dataclass(frozen=True)
class SensorSet:
    stamp_ns: int
    observation: np.ndarray
    """Stacked float32 observation (oldest frame first), as the policy was trained on."""
    new_episode: bool
    duplicate: bool
    """The same set as the previous one, published again; the stack did not advance."""


class SensorSetError(ValueError):
    """A complete set whose content the contract refuses (NaN, wrong ray count, ...)."""


class SensorSetAssembler:
    """Merges per-topic messages by stamp into complete sets and keeps the frame stack."""

    def __init__(
        self, layout: contract.ObservationLayout, topic_names: list[str], max_pending: int = 8
    ) -> None:
        self.layout = layout
        self.topic_names = topic_names
        self.max_pending = max_pending
        self._pending: OrderedDict[int, dict[str, dict[str, np.ndarray]]] = OrderedDict()
        self._stack = contract.FrameStack(layout.frame_stack)
        self._last_stamp_ns: int | None = None
        self._last_frame: np.ndarray | None = None
        self.last_arrival: dict[str, float] = {}
        """Monotonic arrival time of each topic's latest message."""
        self.last_set_time: float | None = None
        """Monotonic time the latest valid set completed."""

    def add(
        self, topic: str, stamp_ns: int, fields: dict[str, np.ndarray], now: float
    ) -> SensorSet | None:
        """Store one message; returns the set it completes, raises SensorSetError."""
        self.last_arrival[topic] = now
        parts = self._pending.setdefault(stamp_ns, {})
        parts[topic] = fields
        if len(parts) < len(self.topic_names):
            while len(self._pending) > self.max_pending:
                self._pending.popitem(last=False)
            return None
        # Complete. Sets started before it lost a message (each topic arrives in order),
        # so they can never complete now.
        while next(iter(self._pending)) != stamp_ns:
            self._pending.popitem(last=False)
        del self._pending[stamp_ns]
        merged = {key: value for part in parts.values() for key, value in part.items()}
        try:
            readings = conversions.readings_from_fields(self.layout.groups, merged)
            frame = contract.frame_from_readings(self.layout, readings)
        except (KeyError, ValueError) as error:
            raise SensorSetError(str(error)) from None
        self.last_set_time = now
        return self._advance(stamp_ns, frame)

    def _advance(self, stamp_ns: int, frame: np.ndarray) -> SensorSet:
        last_stamp = self._last_stamp_ns
        duplicate = stamp_ns == last_stamp and np.array_equal(frame, self._last_frame)
        new_episode = not duplicate and (last_stamp is None or stamp_ns <= last_stamp)
        if new_episode:
            observation = self._stack.reset(frame)
        elif duplicate:
            observation = self._stack.stacked()
        else:
            observation = self._stack.push(frame)
        self._last_stamp_ns, self._last_frame = stamp_ns, frame
        return SensorSet(stamp_ns, observation, new_episode, duplicate)

    def missing_and_stale(self, now: float, timeout: float) -> tuple[list[str], list[str]]:
        """Topics never heard from, and topics whose latest message is older than timeout."""
        missing = [name for name in self.topic_names if name not in self.last_arrival]
        stale = [
            name
            for name in self.topic_names
            if name in self.last_arrival and now - self.last_arrival[name] > timeout
        ]
        return missing, stale


class SensorInputs:
    """Subscribes a node to the sensor topics of a layout (sensor QoS) and feeds an assembler.

    `on_set(sensor_set)` runs for every complete valid set, `on_invalid(message)` for every
    complete set the contract refuses.
    """

    def __init__(
        self,
        node: Node,
        layout: contract.ObservationLayout,
        on_set: Callable[[SensorSet], None],
        on_invalid: Callable[[str], None],
    ) -> None:
        topics = sensor_topics(layout)
        self._on_set = on_set
        self._on_invalid = on_invalid
        self.subscriptions = [
            node.create_subscription(
                topic.message_type, topic.name, self._callback_for(index, topic),
                qos_profile_sensor_data,
            )
            for index, topic in enumerate(topics)
        ]
        # Keyed by the resolved (remapped) names, so causes name the topics a user sees.
        self.topic_names = [subscription.topic_name for subscription in self.subscriptions]
        self.assembler = SensorSetAssembler(layout, self.topic_names)

    def _callback_for(self, index: int, topic: SensorTopic) -> Callable[[Any], None]:
        def callback(message: Any) -> None:
            now = time.monotonic()
            stamp_ns = conversions.stamp_to_ns(message.header.stamp)
            fields = topic.unpack(message)
            try:
                sensor_set = self.assembler.add(self.topic_names[index], stamp_ns, fields, now)
            except SensorSetError as error:
                self._on_invalid(str(error))
                return
            if sensor_set is not None:
                self._on_set(sensor_set)

        return callback
