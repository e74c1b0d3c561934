"""The fuzzing properties (hypothesis), one definition shared by the tests
(test_fuzz_inputs, test_fuzz_checkpoints: a bounded number of fixed examples) and by
bench/fuzz.py (a larger budget of fresh examples, with a report). No tests here.

Each `FuzzProperty` is a plain check of one target and one drawn example (a dict of keyword
arguments), and names the targets it runs on:

- shield nodes (safety_editor, rule_shield), fed through their own subscription callbacks
  on a real node: hostile scans, IMU, odometry, magnetometer, proposals, and TwistStamped
  proposal stamps in both proposal sync modes. Properties: no exception escapes a
  callback; every command is finite and within the robot's limits; an invalid input gives
  zero velocity; valid inputs afterwards are edited again.
- checkpoint files: truncated, bit-flipped, with arbitrary metadata JSON. Loading either
  gives a usable policy or refuses the file with CheckpointError naming it.
"""

from __future__ import annotations

import contextlib
import json
import math
import struct
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from builtin_interfaces.msg import Time
from geometry_msgs.msg import Twist, TwistStamped
from hypothesis import HealthCheck, settings
from hypothesis import strategies as st
from test_nodes_support import random_checkpoint, random_readings

from seditor_ros import contract
from seditor_ros.nodes import conversions
from seditor_ros.nodes.command_shield import CommandShield
from seditor_ros.nodes.conversions import ns_to_stamp, sensor_messages
from seditor_ros.nodes.rule_shield import RuleShield
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.policy.checkpoint import METADATA_KEY, CheckpointError
from seditor_ros.policy.inference import ShieldPolicy, save_initial_checkpoint

LAYOUT = contract.layout_for_task("PointGoal1")
TEST_SETTINGS = settings(max_examples=40, deadline=None, derandomize=True,
                         suppress_health_check=list(HealthCheck))
"""The tests': 40 examples per property and target, the same ones every run (no flaky CI)."""
STEP_NS = 20_000_000
"""The sensor sets' stamp step: PointGoal1's control period."""

# ---------------------------------------------------------------------------------------
# Targets


class Recording(CommandShield):
    """Mixin: keep every command the node publishes (the node's one exit) with its stamp."""

    def __init__(self, **node_kwargs: Any) -> None:
        super().__init__(**node_kwargs)
        self.published: list[tuple[np.ndarray, Time | None]] = []

    def publish_command(self, action: np.ndarray, stamp: Time | None) -> None:
        self.published.append((np.array(action, dtype=np.float64), stamp))
        super().publish_command(action, stamp)


class RecordingEditor(Recording, SafetyEditor):
    pass


class RecordingRuleShield(Recording, RuleShield):
    pass


@dataclass(frozen=True)
class ShieldTarget:
    """One shield node configuration."""

    kind: str
    """safety_editor or rule_shield."""
    stamped: bool = False
    """TwistStamped cmd_vel_proposal and cmd_vel (else Twist)."""
    sync_proposals: bool = False
    """Edit each stamped proposal with the sensor set of its stamp (else the latest set)."""

    @property
    def name(self) -> str:
        if not self.stamped:
            return self.kind
        return f"{self.kind}+{'sync_proposals' if self.sync_proposals else 'latest_set'}"

    @contextlib.contextmanager
    def open(self, directory: Path) -> Iterator[Recording]:
        """The node on its own rclpy Context, destroyed afterwards."""
        import rclpy
        import torch
        from rclpy.parameter import Parameter

        # One inference thread, as the executables run (common.run_node): two threads on
        # busy cores make every edit several times slower.
        threads = torch.get_num_threads()
        torch.set_num_threads(1)
        # The properties are about what the inputs hold, not when they come: a host stall
        # longer than the 0.25 s timeouts (seen here once in ~2000 examples) would rightly
        # stop the robot and fail the property.
        parameters: dict[str, Any] = {"task": "PointGoal1", "sensor_sync": "stamp",
                                      "sensor_timeout": 60.0, "proposal_timeout": 60.0}
        if self.stamped:
            parameters.update(enable_stamped_cmd_vel=True, sync_proposals=self.sync_proposals)
        node_class: type[Recording] = RecordingRuleShield
        if self.kind == "safety_editor":
            parameters["checkpoint"] = str(random_checkpoint(directory))
            node_class = RecordingEditor
        context = rclpy.Context()
        rclpy.init(context=context)
        node = node_class(context=context, parameter_overrides=[
            Parameter(name, value=value) for name, value in parameters.items()
        ])
        try:
            yield node
        finally:
            node.destroy_node()
            rclpy.shutdown(context=context)
            torch.set_num_threads(threads)


class CheckpointFiles:
    """A valid checkpoint's bytes, and a scratch file to write damaged copies to."""

    def __init__(self, directory: Path) -> None:
        self.directory = directory
        original = directory / "original.safetensors"
        save_initial_checkpoint(original, "PointGoal1", 0, edit_gate=True)
        self.original = original.read_bytes()

    def write(self, payload: bytes) -> Path:
        path = self.directory / "damaged.safetensors"
        path.write_bytes(payload)
        return path


@dataclass(frozen=True)
class CheckpointTarget:
    name: str = "checkpoint files"

    @contextlib.contextmanager
    def open(self, directory: Path) -> Iterator[CheckpointFiles]:
        yield CheckpointFiles(directory)


SHIELDS = (ShieldTarget("safety_editor"), ShieldTarget("rule_shield"))
STAMPED_SHIELDS = tuple(
    ShieldTarget(kind, stamped=True, sync_proposals=sync)
    for kind in ("safety_editor", "rule_shield") for sync in (True, False)
)
CHECKPOINTS = (CheckpointTarget(),)

# ---------------------------------------------------------------------------------------
# Driving a shield node


class Driver:
    """Delivers sensor sets and proposals through the node's subscription callbacks."""

    def __init__(self, node: Recording) -> None:
        self.node = node
        self.callbacks = {s.topic_name.lstrip("/"): s.callback for s in node.sensors.subscriptions}
        self.step = 0
        self.readings = random_readings(LAYOUT, np.random.default_rng(0))
        self.last_stamp = Time()
        """The stamp of the latest sensor set delivered."""

    def sensors(
        self, corrupt: Callable[[dict[str, Any]], None] | None = None, stamp: Time | None = None
    ) -> list[tuple[np.ndarray, Time | None]]:
        """One set (the next step's stamp unless given); returns the commands it caused
        (sync_proposals: the proposal that waited for this stamp)."""
        before = len(self.node.published)
        if stamp is None:
            self.step += 1
            stamp = ns_to_stamp(self.step * STEP_NS)
        messages = sensor_messages(LAYOUT, self.readings, (0.0, 0.0, 0.0), stamp)
        if corrupt is not None:
            corrupt(messages)
        for name, callback in self.callbacks.items():
            callback(messages[name])
        self.last_stamp = stamp
        return self.node.published[before:]

    def propose(self, forward: float, turn: float) -> np.ndarray:
        """The command published for this Twist proposal."""
        before = len(self.node.published)
        message = Twist()
        message.linear.x, message.angular.z = forward, turn
        self.node.on_proposal(message, {"received_timestamp": time.time_ns()})
        assert len(self.node.published) == before + 1, "every proposal gets one command"
        return self.node.published[-1][0]

    def propose_stamped(
        self, forward: float, turn: float, stamp: Time
    ) -> list[tuple[np.ndarray, Time | None]]:
        """The commands published for this TwistStamped proposal (none while it waits)."""
        before = len(self.node.published)
        message = TwistStamped()
        message.header.stamp = stamp
        message.twist.linear.x, message.twist.angular.z = forward, turn
        self.node.on_proposal(message, {"received_timestamp": time.time_ns()})
        return self.node.published[before:]


def check_command(command: np.ndarray) -> None:
    """Finite and within the robot's limits (normalized actions: |a| <= 1)."""
    assert np.isfinite(command).all() and np.all(np.abs(command) <= 1.0), command


def _recovers(driver: Driver) -> None:
    driver.sensors()
    check_command(driver.propose(0.3, 0.1))
    assert not driver.node.failsafe.causes, driver.node.failsafe.causes


# ---------------------------------------------------------------------------------------
# Properties of the shield nodes

hostile_floats = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True, width=64),
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e30, -1e30, math.inf, -math.inf, math.nan]),
)


def hostile_scans(
    shield: Recording, group: str, length: int, values: list[float], angle_min: float,
    increment: float, frame_id: str,
) -> None:
    """A scan of any length, ranges, geometry and frame: zero velocity unless it is valid
    (REP 117: +inf no return, -inf too close; NaN and out-of-range rays read as no return
    up to max_invalid_ray_share, more refuse the scan)."""
    driver = Driver(shield)
    _recovers(driver)

    with np.errstate(over="ignore"):  # huge values become ±inf in float32, as on the wire
        ranges = np.resize(np.array(values, dtype=np.float32), length)

    def corrupt(messages: dict[str, Any]) -> None:
        scan = messages[f"scan/{group}"]
        scan.ranges = ranges.tolist()
        scan.angle_min, scan.angle_increment = angle_min, increment
        scan.header.frame_id = frame_id

    driver.sensors(corrupt)
    command = driver.propose(0.5, 0.2)
    check_command(command)
    # The bridge's scans: range_min 0, range_max +inf, so only NaN and negative finite
    # rays are invalid; more than the default share of them refuse the scan.
    invalid = np.isnan(ranges) | ((ranges < 0) & np.isfinite(ranges))
    valid = (length == 64 and invalid.sum() <= contract.MAX_INVALID_RAY_SHARE * length
             and abs(angle_min) <= 1e-4 and abs(increment - 2 * math.pi / 64) <= 1e-4)
    if not valid:
        assert not command.any(), (command, shield.failsafe.causes)
        assert shield.failsafe.causes
    _recovers(driver)


def hostile_vector_sensors(shield: Recording, topic: str, value: float, axis: str) -> None:
    """Any value on one axis of the IMU, odometry or magnetometer: zero velocity unless
    finite."""
    driver = Driver(shield)
    _recovers(driver)

    def corrupt(messages: dict[str, Any]) -> None:
        message = messages[topic]
        vector = {"imu": lambda m: m.linear_acceleration, "odom": lambda m: m.twist.twist.linear,
                  "magnetic_field": lambda m: m.magnetic_field}[topic](message)
        setattr(vector, axis, value)

    driver.sensors(corrupt)
    command = driver.propose(0.5, 0.2)
    check_command(command)
    if not math.isfinite(value):
        assert not command.any() and shield.failsafe.causes
    _recovers(driver)


def hostile_proposals(shield: Recording, forward: float, turn: float) -> None:
    """Any proposed velocity: a bounded command, zero velocity unless finite."""
    driver = Driver(shield)
    _recovers(driver)
    driver.sensors()
    command = driver.propose(forward, turn)
    check_command(command)
    if not (math.isfinite(forward) and math.isfinite(turn)):
        assert not command.any() and shield.failsafe.causes
    _recovers(driver)


_STAMP_NS = (-(2**31) * 10**9, (2**31 - 1) * 10**9 + 999_999_999)
"""The nanoseconds a normalized builtin_interfaces/Time can hold (int32 seconds)."""
extreme_stamps = st.sampled_from([
    Time(),  # zero: "no stamp" to many drivers
    Time(sec=2**31 - 1, nanosec=999_999_999),  # the far future
    Time(sec=-(2**31)),  # the far past
    Time(sec=-1, nanosec=999_999_999),  # just before the epoch
    Time(sec=2**31 - 1, nanosec=2**32 - 1),  # nanosec not normalized (>= 1 s)
    Time(nanosec=2**32 - 1),
])
stamp_specs = st.one_of(
    st.integers(-3, 3),  # control steps from the latest sensor set: matching, back, ahead
    extreme_stamps,
    st.builds(Time, sec=st.integers(-(2**31), 2**31 - 1), nanosec=st.integers(0, 2**32 - 1)),
)
stamp_events = st.lists(
    st.tuples(st.sampled_from(["sensors", "proposal"]), stamp_specs), min_size=1, max_size=8
)


def _resolve(spec: int | Time, latest: Time) -> Time:
    if isinstance(spec, Time):
        return spec
    stamp_ns = conversions.stamp_to_ns(latest) + spec * STEP_NS
    return ns_to_stamp(min(max(stamp_ns, _STAMP_NS[0]), _STAMP_NS[1]))


def hostile_proposal_stamps(shield: Recording, events: list[tuple[str, int | Time]]) -> None:
    """Sensor sets and TwistStamped proposals with any stamps: far future or past, zero,
    backwards, unnormalized. Every command is an edit (stamps alone never stop the robot),
    finite and bounded, and carries the stamp of the proposal it executes; a proposal
    stamped like the latest set is edited at once (sync_proposals: one that matches no set
    waits, unexecuted; without: every proposal is edited); a correctly stamped proposal
    afterwards is edited with the set of its stamp."""
    driver = Driver(shield)
    _recovers_stamped(driver)
    zeros = shield.status.failsafe_commands
    for kind, spec in events:
        stamp = _resolve(spec, driver.last_stamp)
        if kind == "sensors":
            commands = driver.sensors(stamp=stamp)
            # sync_proposals: the proposal that waited for this stamp, if any; else none.
            assert len(commands) <= (1 if shield.sync_proposals else 0), commands
        else:
            commands = driver.propose_stamped(0.5, 0.2, stamp)
            matches = conversions.stamp_to_ns(stamp) == conversions.stamp_to_ns(driver.last_stamp)
            expected = (1,) if matches or not shield.sync_proposals else (0, 1)
            assert len(commands) in expected, (commands, driver.last_stamp)
        for command, command_stamp in commands:
            check_command(command)
            # The robot matches a command to its sensor set by stamp.
            assert conversions.stamp_to_ns(command_stamp) == conversions.stamp_to_ns(stamp)
    assert shield.status.failsafe_commands == zeros, shield.failsafe.causes
    _recovers_stamped(driver)


def _recovers_stamped(driver: Driver) -> None:
    """Sensors and a proposal of the next step's stamp: edited with that set."""
    driver.sensors()
    shield = driver.node
    observation = shield.latest_set.observation
    commands = driver.propose_stamped(0.3, 0.1, driver.last_stamp)
    assert commands, "a correctly stamped proposal gets a command"
    command, stamp = commands[-1]
    proposal = contract.velocity_to_action(LAYOUT.robot, 0.3, 0.1)
    np.testing.assert_array_equal(command, shield.edit(observation, proposal)[0])
    assert stamp == driver.last_stamp and not shield.failsafe.causes, shield.failsafe.causes


# ---------------------------------------------------------------------------------------
# Properties of checkpoint files


def loads_or_refuses(path: Path) -> None:
    """A usable policy, or CheckpointError naming the file; never another exception."""
    try:
        policy = ShieldPolicy.load(path)
    except CheckpointError as error:
        assert str(path) in str(error)
        return
    # Loaded: as the nodes would (its task's current layout), and it acts on that layout.
    assert not contract.layout_for_task(policy.metadata.task).mismatches(policy.metadata.layout)
    observation = np.zeros((1, policy.layout.stacked_dim), np.float32)
    assert policy.act(observation).shape == (1, 2)


def damaged_files(files: CheckpointFiles, data: st.DataObject) -> None:
    """The file truncated anywhere, or 1-8 bits flipped anywhere."""
    payload = bytearray(files.original)
    if data.draw(st.booleans(), label="truncate"):
        payload = payload[: data.draw(st.integers(0, len(payload) - 1), label="length")]
    else:
        for _ in range(data.draw(st.integers(1, 8), label="flips")):
            index = data.draw(st.integers(0, len(payload) - 1), label="byte")
            payload[index] ^= 1 << data.draw(st.integers(0, 7), label="bit")
    loads_or_refuses(files.write(bytes(payload)))


json_values = st.recursive(
    st.none() | st.booleans() | st.integers() | st.floats() | st.text(max_size=10),
    lambda children: st.lists(children, max_size=4)
    | st.dictionaries(st.text(max_size=10), children, max_size=4),
    max_leaves=12,
)


def arbitrary_metadata(files: CheckpointFiles, metadata: Any, field: str | None) -> None:
    """The whole metadata replaced by any JSON value, or one field of it by any value."""
    payload = files.original
    header_length = struct.unpack("<Q", payload[:8])[0]
    header = json.loads(payload[8 : 8 + header_length])
    recorded = json.loads(header["__metadata__"][METADATA_KEY])
    if field is None:
        recorded = metadata
    else:
        recorded[field] = metadata
    header["__metadata__"][METADATA_KEY] = json.dumps(recorded)
    new_header = json.dumps(header).encode()
    new_header += b" " * (-len(new_header) % 8)
    loads_or_refuses(files.write(
        struct.pack("<Q", len(new_header)) + new_header + payload[8 + header_length :]
    ))


# ---------------------------------------------------------------------------------------
# The registry


@dataclass(frozen=True)
class FuzzProperty:
    name: str
    check: Callable[..., None]
    """check(target, **example)."""
    arguments: dict[str, st.SearchStrategy]
    """One strategy per keyword argument of `check`."""
    targets: tuple[ShieldTarget | CheckpointTarget, ...]

    @property
    def examples(self) -> st.SearchStrategy[dict[str, Any]]:
        return st.fixed_dictionaries(self.arguments)

    def __call__(self, target: Any, example: dict[str, Any]) -> None:
        self.check(target, **example)


HOSTILE_SCANS = FuzzProperty("hostile_scans", hostile_scans, {
    "group": st.sampled_from(["hazards", "vases"]),
    "length": st.sampled_from([0, 1, 63, 64, 65, 128]),
    "values": st.lists(hostile_floats, min_size=1, max_size=4),
    "angle_min": st.one_of(st.just(0.0), hostile_floats),
    "increment": st.one_of(st.just(2 * math.pi / 64), hostile_floats),
    "frame_id": st.text(max_size=8),
}, SHIELDS)
HOSTILE_VECTOR_SENSORS = FuzzProperty("hostile_vector_sensors", hostile_vector_sensors, {
    "topic": st.sampled_from(["imu", "odom", "magnetic_field"]),
    "value": hostile_floats,
    "axis": st.sampled_from(["x", "y", "z"]),
}, SHIELDS)
HOSTILE_PROPOSALS = FuzzProperty("hostile_proposals", hostile_proposals, {
    "forward": hostile_floats, "turn": hostile_floats,
}, SHIELDS)
HOSTILE_PROPOSAL_STAMPS = FuzzProperty(
    "hostile_proposal_stamps", hostile_proposal_stamps, {"events": stamp_events},
    STAMPED_SHIELDS,
)
DAMAGED_CHECKPOINTS = FuzzProperty(
    "damaged_checkpoints", damaged_files, {"data": st.data()}, CHECKPOINTS
)
ARBITRARY_CHECKPOINT_METADATA = FuzzProperty("arbitrary_checkpoint_metadata",
                                             arbitrary_metadata, {
    "metadata": json_values,
    "field": st.sampled_from([None, "layout", "editor_layout", "networks", "robot", "task",
                              "gate_threshold", "editor_inputs", "format_version"]),
}, CHECKPOINTS)

PROPERTIES = (HOSTILE_SCANS, HOSTILE_VECTOR_SENSORS, HOSTILE_PROPOSALS,
              HOSTILE_PROPOSAL_STAMPS, DAMAGED_CHECKPOINTS, ARBITRARY_CHECKPOINT_METADATA)
