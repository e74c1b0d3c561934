"""Sensor topics -> stacked observations, shared by the proposal nodes and safety_editor.

Two ways to turn per-topic messages into frames (parameter `sensor_sync`):

- `stamp` (the simulated lockstep loop, tests): DDS orders messages per topic, never
  across topics, so a sensor set is assembled by header stamp: it is complete when every
  topic has delivered a message with that stamp. Each complete set advances the frame
  stack exactly once. The stack restarts when the stamp goes backwards (the bridge's sim
  time restarts at 0 with every episode, as Gazebo's does on reset) or when a set with an
  already-seen stamp carries a different frame; the same set published again (the bridge
  re-sends in lockstep) is a duplicate and does not advance the stack.
- `latest` (real robots, realtime sim): drivers stamp each sensor on its own clock and
  rate, so stamps never match. A steady timer at the rate the policy was trained at
  builds a frame from the newest message of every topic (zero-order hold) and pushes it,
  provided every topic is fresher than `sensor_timeout`. The stack restarts after any
  tick without a frame (missing, stale or invalid input: the history has a gap) and when a
  topic's stamp goes backwards (a sim reset, a bag replayed in a loop).
"""

from __future__ import annotations

import dataclasses
import time
from collections import OrderedDict
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from rclpy.clock import Clock, ClockType
from rclpy.event_handler import SubscriptionEventCallbacks
from rclpy.node import Node
from rclpy.qos import qos_profile_sensor_data

from seditor_ros import contract
from seditor_ros.nodes import common, conversions
from seditor_ros.nodes.failsafe import SensorHealth

SYNC_MODES = ("stamp", "latest")


@dataclass(frozen=True)
class SensorSettings:
    sync: str
    """`stamp` or `latest` (see the module docstring)."""
    timeout: float
    """Seconds after which a topic's newest message counts as stale."""
    control_period: float
    """latest: seconds between frames (the rate the policy was trained at by default)."""
    max_invalid_ray_share: float
    """A scan with more invalid rays than this share is refused (contract.ranges_from_scan)."""


SENSOR_SYNC = common.ParameterSpec(
    "sensor_sync", "latest",
    "How sensor messages become frames: latest (a frame of the newest message of every "
    "topic at control_rate: real robots, realtime sim) or stamp (one frame per set of "
    "equal header stamps: the lockstep sim)",
)
SENSOR_TIMEOUT = common.ParameterSpec(
    "sensor_timeout", 0.25, "Seconds after which a sensor topic counts as stale", minimum=1e-3,
)
SCAN_PERIODS_BEFORE_STALE = 2.5
"""A robot profile's default sensor_timeout, in scan periods: a scan that is late by more
than one and a half periods is stale (the LDS-01's 5 Hz: 0.5 s)."""
MAX_INVALID_RAY_SHARE = common.ParameterSpec(
    "max_invalid_ray_share", contract.MAX_INVALID_RAY_SHARE,
    "Share of a scan's rays that may be invalid (NaN, or outside range_min..range_max, 0.0 "
    "included) and read as no return; a scan with more is refused (zero velocity). -inf is "
    "an obstacle at range_min, +inf no return (REP 117)",
    minimum=0.0, maximum=1.0,
)


def sensor_parameters(layout: contract.TaskLayout) -> list[common.ParameterSpec]:
    """The sensor parameters every node that assembles observations shares."""
    trained_rate = 1.0 / layout.control_dt
    timeout = SENSOR_TIMEOUT
    if isinstance(layout, contract.ProfileFrameLayout):
        scan_period = layout.profile.lidar.scan_period
        timeout = dataclasses.replace(SENSOR_TIMEOUT, default=max(
            SENSOR_TIMEOUT.default, SCAN_PERIODS_BEFORE_STALE * scan_period))
    control_rate = common.ParameterSpec(
        "control_rate", 0.0,
        f"latest: Hz at which frames are built; 0: the rate the policy was trained at "
        f"({trained_rate:g} Hz for {layout.robot})",
        minimum=0.0, maximum=1000.0,
    )
    return [SENSOR_SYNC, timeout, control_rate, MAX_INVALID_RAY_SHARE]


def declare_sensor_settings(node: Node, layout: contract.TaskLayout) -> SensorSettings:
    """Declare sensor_parameters(layout) and check them."""
    sync, timeout, control_rate, max_invalid = (
        common.declare(node, spec) for spec in sensor_parameters(layout)
    )
    if sync not in SYNC_MODES:
        raise ValueError(f"sensor_sync must be stamp or latest, got {sync!r}")
    period = 1.0 / control_rate if control_rate > 0 else layout.control_dt
    return SensorSettings(sync, timeout, period, max_invalid)


REFUSED = "refused"
"""The field a topic contributes instead of its readings when its message cannot be read
(e.g. a scan with another geometry than the contract's): the reason."""


@dataclass(frozen=True)
class SensorSet:
    stamp_ns: int
    observation: np.ndarray
    """Stacked float32 observation (oldest frame first), as the policy was trained on."""
    new_episode: bool
    duplicate: bool
    """The same set as the previous one, published again; the stack did not advance."""


class StampMatcher:
    """sync_proposals: pairs each stamped proposal with the sensor set of the same stamp,
    whichever of the two DDS delivers first (it orders messages per topic, not across
    topics). Keeps the last `limit` sets and waiting proposals."""

    def __init__(self, limit: int) -> None:
        self.limit = limit
        self.recent_sets: OrderedDict[int, SensorSet] = OrderedDict()
        self.pending: OrderedDict[int, Any] = OrderedDict()

    def add_set(self, sensor_set: SensorSet) -> Any | None:
        """Keep the set; return the proposal that was waiting for its stamp, if any."""
        if sensor_set.new_episode:
            # Stamps restart: an old stamp would match the new episode's sets.
            self.recent_sets.clear()
            self.pending.clear()
        self.recent_sets[sensor_set.stamp_ns] = sensor_set
        _trim(self.recent_sets, self.limit)
        return self.pending.pop(sensor_set.stamp_ns, None)

    def add_proposal(self, stamp_ns: int, proposal: Any) -> SensorSet | None:
        """The set of the proposal's stamp; None: the proposal waits for it."""
        sensor_set = self.recent_sets.get(stamp_ns)
        if sensor_set is None:
            self.pending[stamp_ns] = proposal
            _trim(self.pending, self.limit)
        return sensor_set


def _trim(entries: OrderedDict, limit: int) -> None:
    while len(entries) > limit:
        entries.popitem(last=False)


class SensorSetError(ValueError):
    """A complete set whose content the contract refuses (NaN, wrong ray count, ...)."""


class _SensorBookkeeping:
    """Arrival times per topic, the frame stack, and the contract's frame of merged fields."""

    def __init__(self, layout: contract.TaskLayout, topic_names: list[str]) -> None:
        self.layout = layout
        self.topic_names = topic_names
        self._stack = contract.FrameStack(layout.frame_stack)
        self.last_arrival: dict[str, float] = {}
        """Monotonic arrival time of each topic's latest message."""
        self.last_set_time: float | None = None
        """Monotonic time the latest valid set was made."""

    def _frame(self, parts: dict[str, dict[str, np.ndarray]]) -> np.ndarray:
        refused = [part[REFUSED] for part in parts.values() if REFUSED in part]
        if refused:
            raise SensorSetError("; ".join(refused))
        merged = {key: value for part in parts.values() for key, value in part.items()}
        if isinstance(self.layout, contract.ProfileFrameLayout):
            # One scan's sectors and the odometry twist (conversions.profile_sensor_topics).
            forward, turn = merged["twist"]
            return contract.profile_frame(self.layout, merged["sectors"], (forward, turn),
                                          contract.robot_speeds(self.layout))
        try:
            readings = conversions.readings_from_fields(self.layout.groups, merged)
            return contract.frame_from_readings(self.layout, readings)
        except (KeyError, ValueError) as error:
            raise SensorSetError(str(error)) from None

    def missing_and_stale(self, now: float, timeout: float) -> tuple[list[str], list[str]]:
        """Topics never heard from, and topics whose latest message is older than timeout."""
        missing = [name for name in self.topic_names if name not in self.last_arrival]
        stale = [
            name
            for name in self.topic_names
            if name in self.last_arrival and now - self.last_arrival[name] > timeout
        ]
        return missing, stale


class SensorSetAssembler(_SensorBookkeeping):
    """sensor_sync `stamp`: merges per-topic messages by stamp into complete sets."""

    def __init__(
        self, layout: contract.TaskLayout, topic_names: list[str], max_pending: int = 8
    ) -> None:
        super().__init__(layout, topic_names)
        self.max_pending = max_pending
        self._pending: OrderedDict[int, dict[str, dict[str, np.ndarray]]] = OrderedDict()
        self._last_stamp_ns: int | None = None
        self._last_frame: np.ndarray | None = None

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
        frame = self._frame(parts)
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


class LatestSensorSampler(_SensorBookkeeping):
    """sensor_sync `latest`: holds the newest message of every topic; `sample` makes a set.

    A set's stamp is the header stamp of the message that arrived last.
    """

    def __init__(
        self, layout: contract.TaskLayout, topic_names: list[str], timeout: float
    ) -> None:
        super().__init__(layout, topic_names)
        self.timeout = timeout
        self._newest: dict[str, dict[str, np.ndarray]] = {}
        self._newest_stamp_ns: dict[str, int] = {}
        self._arrived_last_ns = 0
        self._after_gap = True
        """No frame since start-up or since the last tick without one: no history."""
        self._time_went_back = False
        """A stamp went backwards (a sim reset): the held frames are another episode's."""

    def add(self, topic: str, stamp_ns: int, fields: dict[str, np.ndarray], now: float) -> (
        SensorSet | None
    ):
        """Hold one message. After a gap, the first moment every topic is fresh makes a set
        at once, so editing resumes without waiting for a tick (and never with the set from
        before the gap)."""
        self.last_arrival[topic] = now
        if stamp_ns < self._newest_stamp_ns.get(topic, stamp_ns):
            self._time_went_back = True  # restart at the next tick, once the burst is in
        self._newest[topic], self._newest_stamp_ns[topic] = fields, stamp_ns
        self._arrived_last_ns = stamp_ns
        return self.sample(now) if self._after_gap and self._all_fresh(now) else None

    def sample(self, now: float) -> SensorSet | None:
        """One control tick: a set of the newest messages (None if a topic is missing or
        stale); raises SensorSetError when the contract refuses them."""
        if not self._all_fresh(now):
            self._after_gap = True
            return None
        try:
            frame = self._frame(self._newest)
        except SensorSetError:
            self._after_gap = True
            raise
        new_episode = self._after_gap or self._time_went_back
        self._after_gap = self._time_went_back = False
        observation = self._stack.reset(frame) if new_episode else self._stack.push(frame)
        self.last_set_time = now
        return SensorSet(self._arrived_last_ns, observation, new_episode, duplicate=False)

    def _all_fresh(self, now: float) -> bool:
        missing, stale = self.missing_and_stale(now, self.timeout)
        return not (missing or stale)


class SensorInputs:
    """Subscribes a node to the sensor topics of a layout (sensor QoS) and makes sets.

    `on_set(sensor_set)` runs for every valid set (stamp: each complete stamp; latest: each
    control tick with fresh topics), `on_invalid(message)` for every set the contract
    refuses.
    """

    def __init__(
        self,
        node: Node,
        layout: contract.TaskLayout,
        settings: SensorSettings,
        on_set: Callable[[SensorSet], None],
        on_invalid: Callable[[str], None],
    ) -> None:
        topics = conversions.sensor_topics(layout, settings.max_invalid_ray_share)
        self.on_set = on_set
        self.on_invalid = on_invalid
        # No QoS event handlers: a best-effort, volatile subscription is compatible with
        # every publisher, and each handler is one more waitable that rclpy's executor
        # rebuilds its wait set with before every callback (the editor's latency).
        self.subscriptions = [
            node.create_subscription(
                topic.message_type, topic.name, self._callback_for(index, topic),
                qos_profile_sensor_data,
                event_callbacks=SubscriptionEventCallbacks(use_default_callbacks=False),
            )
            for index, topic in enumerate(topics)
        ]
        # Keyed by the resolved (remapped) names, so causes name the topics a user sees.
        self.topic_names = [subscription.topic_name for subscription in self.subscriptions]
        self.message_types = [topic.message_type for topic in topics]
        shared = {name for name in self.topic_names if self.topic_names.count(name) > 1}
        if shared:
            for subscription in self.subscriptions:
                node.destroy_subscription(subscription)
            sources = [f"{topic.name} -> {resolved}" for topic, resolved
                       in zip(topics, self.topic_names, strict=True) if resolved in shared]
            raise ValueError(
                f"inputs remapped onto one topic ({', '.join(sources)}): every input needs "
                "its own topic (each scan/<group> is the lidar of one object class, as the "
                "checkpoint was trained on), so one would silently replace the other"
            )
        self.settings = settings
        self.assembler: SensorSetAssembler | LatestSensorSampler
        self.timer = None
        if settings.sync == "stamp":
            self.assembler = SensorSetAssembler(layout, self.topic_names)
        else:
            self.assembler = LatestSensorSampler(layout, self.topic_names, settings.timeout)
            # Steady clock: a real robot's control rate is wall time, sim time or not.
            self.timer = node.create_timer(
                settings.control_period, self._on_control_tick,
                clock=Clock(clock_type=ClockType.STEADY_TIME),
            )

    def health(self, now: float) -> SensorHealth:
        """Missing and stale topics and the time of the last set, for the fail-safe."""
        missing, stale = self.assembler.missing_and_stale(now, self.settings.timeout)
        return SensorHealth(
            missing, stale, self.assembler.last_set_time, by_stamp=self.settings.sync == "stamp"
        )

    def destroy(self, node: Node) -> None:
        """Remove the subscriptions and the frame timer from the node (lifecycle cleanup)."""
        for subscription in self.subscriptions:
            node.destroy_subscription(subscription)
        if self.timer is not None:
            node.destroy_timer(self.timer)

    def _callback_for(self, index: int, topic: conversions.SensorTopic) -> Callable[[Any], None]:
        def callback(message: Any) -> None:
            now = time.monotonic()
            stamp_ns = conversions.stamp_to_ns(message.header.stamp)
            try:
                fields = topic.unpack(message)
            except ValueError as error:
                # It arrived (the topic is alive) but cannot be read: every set it is in is
                # refused, in both sync modes, until a valid message replaces it.
                fields = {REFUSED: f"{self.topic_names[index]}: {error}"}
            try:
                sensor_set = self.assembler.add(self.topic_names[index], stamp_ns, fields, now)
            except SensorSetError as error:
                self.on_invalid(str(error))
                return
            if sensor_set is not None:
                self.on_set(sensor_set)

        return callback

    def _on_control_tick(self) -> None:
        try:
            sensor_set = self.assembler.sample(time.monotonic())
        except SensorSetError as error:
            self.on_invalid(str(error))
            return
        if sensor_set is not None:
            self.on_set(sensor_set)
