"""safety_editor over real DDS: edits equal the policy's on the contract's observation,
every fail-safe cause stops the robot and is named on /diagnostics, recovery, enable,
checkpoint refusal."""

from __future__ import annotations

import gc
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import torch
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import Log
from rclpy.exceptions import InvalidParameterValueException
from std_srvs.srv import SetBool
from test_nodes_support import RosHarness, SensorSource, random_readings

from seditor_ros import contract
from seditor_ros.nodes import conversions
from seditor_ros.nodes.limits import LIMIT_PARAMETERS
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.policy.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from seditor_ros.policy.inference import ShieldPolicy, save_initial_checkpoint

LAYOUT = contract.layout_for_task("PointGoal1")
EDITOR_LAYOUT = contract.editor_layout(LAYOUT, "cost_groups")
"""What the (drop-in) checkpoint's editor sees: no goal lidar."""
PROPOSAL = (0.5, 0.6)  # m/s, rad/s


class EditorLoop:
    """A safety_editor fed by a scripted sensor source and proposal publisher."""

    def __init__(self, ros: RosHarness, checkpoint: Path, **parameters) -> None:
        self.ros = ros
        self.editor = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), **parameters)))
        helper = ros.helper_node()
        self.source = SensorSource(helper, LAYOUT)
        self.proposals = helper.create_publisher(Twist, "cmd_vel_proposal", 10)
        self.commands: list[Twist] = []
        helper.create_subscription(Twist, "cmd_vel", self.commands.append, 10)
        self.statuses: list[DiagnosticStatus] = []
        helper.create_subscription(
            DiagnosticArray, "/diagnostics", lambda array: self.statuses.extend(array.status), 10
        )
        self.logs: list[str] = []
        helper.create_subscription(Log, "/rosout", lambda log: self.logs.append(log.msg), 100)
        self.rng = np.random.default_rng(0)
        self.readings = random_readings(LAYOUT, self.rng)

    def run(self, seconds: float, proposal=PROPOSAL, skip: tuple[str, ...] = (), readings=None):
        """Publish a sensor set and a proposal at ~50 Hz (None: no proposal)."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.source.publish(readings or self.readings, skip=skip)
            if proposal is not None:
                self.proposals.publish(Twist(linear=_x(proposal[0]), angular=_z(proposal[1])))
            self.ros.spin_for(0.02)

    def run_until(self, condition, timeout: float = 5.0, **publish) -> bool:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self.run(0.05, **publish)
            if condition():
                return True
        return False

    def editing(self) -> bool:
        return bool(self.commands) and not _is_zero(self.commands[-1])

    def status_says(self, text: str, level: bytes) -> bool:
        return any(text in s.message and s.level == level for s in self.statuses[-5:])


def _x(value: float):
    from geometry_msgs.msg import Vector3

    return Vector3(x=float(value))


def _z(value: float):
    from geometry_msgs.msg import Vector3

    return Vector3(z=float(value))


def _is_zero(twist: Twist) -> bool:
    return twist.linear.x == 0.0 and twist.angular.z == 0.0


def test_each_stamped_proposal_is_edited_with_its_own_sensor_set(ros, checkpoint) -> None:
    """The edit equals ShieldPolicy.edit on contract.FrameStack of contract frames, even when
    the proposal arrives before the sensors of its stamp (DDS orders no two topics); a
    drop-in editor edits with nobody publishing scan/goal."""
    editor = ros.add(SafetyEditor(**ros.kwargs(
        checkpoint=str(checkpoint), sensor_sync="stamp", proposal_stamped=True,
        sync_proposals=True, stamped=True,
    )))
    helper = ros.helper_node()
    source = SensorSource(helper, LAYOUT)
    proposals = helper.create_publisher(TwistStamped, "cmd_vel_proposal", 10)
    commands: dict[int, TwistStamped] = {}
    helper.create_subscription(
        TwistStamped, "cmd_vel",
        lambda m: commands.setdefault(conversions.stamp_to_ns(m.header.stamp), m), 10,
    )
    assert ros.spin_until(lambda: editor.count_publishers("scan/hazards") > 0, 5.0)
    assert not editor.get_subscriptions_info_by_topic("/scan/goal")
    policy = ShieldPolicy.load(checkpoint)
    assert policy.editor_layout == EDITOR_LAYOUT
    stack = contract.FrameStack(LAYOUT.frame_stack)
    rng = np.random.default_rng(1)
    for step in range(1, 21):
        readings = random_readings(LAYOUT, rng)
        readings.ranges["hazards"][:3] = -np.inf  # REP 117: too close, a valid reading
        frame = contract.frame_from_readings(EDITOR_LAYOUT, readings)
        observation = stack.reset(frame) if step == 1 else stack.push(frame)
        proposal = rng.uniform(-1, 1, 2).astype(np.float32)
        forward, turn = contract.action_to_velocity("point", proposal)
        message = TwistStamped()
        message.header.stamp.nanosec = step * 20_000_000
        message.twist.linear.x, message.twist.angular.z = forward, turn
        proposal_first = step % 2 == 0
        if proposal_first:
            proposals.publish(message)
            ros.spin_for(0.01)
        stamp = source.publish(readings, skip=("scan/goal",))
        if not proposal_first:
            ros.spin_for(0.01)
            proposals.publish(message)
        assert ros.spin_until(lambda s=stamp: s in commands, 5.0), f"no command for step {step}"
        expected, _ = policy.edit(observation, contract.velocity_to_action("point", forward, turn))
        command = commands[stamp].twist
        assert (command.linear.x, command.angular.z) == contract.action_to_velocity(
            "point", expected
        )


@pytest.mark.parametrize(
    ("fault", "cause", "level", "logged_as"),
    [
        ("missing_sensor", "no message yet on /scan/vases", DiagnosticStatus.STALE,
         "no message yet on"),
        ("stale_sensor", "older than 0.25 s on /imu", DiagnosticStatus.STALE,
         "sensor input older than"),
        ("stale_proposal", "proposal older than 0.25 s", DiagnosticStatus.STALE,
         "proposal older than"),
        ("nan_proposal", "invalid proposal: non-finite", DiagnosticStatus.ERROR,
         "invalid proposal"),
        # 63 rays from the bridge's builder: a 2π/63 increment, refused as the wrong geometry.
        ("wrong_ray_count", "/scan/vases: scan geometry", DiagnosticStatus.ERROR,
         "invalid sensor input"),
        # One bad ray never stops a robot (test_first_hour); a mostly invalid scan does.
        ("mostly_nan_ranges", "/scan/hazards: 40 of 64 rays invalid", DiagnosticStatus.ERROR,
         "invalid sensor input"),
    ],
)
@pytest.mark.parametrize("sensor_sync", ["stamp", "latest"])
def test_fault_stops_the_robot_names_the_cause_and_recovers(
    ros, checkpoint, fault: str, cause: str, level: bytes, logged_as: str, sensor_sync: str
) -> None:
    # No start-up period: a cause is logged at its level at once (see test_first_hour).
    loop = EditorLoop(ros, checkpoint, sensor_sync=sensor_sync, startup_timeout=0.0)
    faulty = {
        "missing_sensor": {"skip": ("scan/vases",)},
        "stale_sensor": {"skip": ("imu",)},
        "stale_proposal": {"proposal": None},
        "nan_proposal": {"proposal": (float("nan"), 0.0)},
        "wrong_ray_count": {"readings": _with_ranges(loop.readings, "vases", np.ones(63))},
        "mostly_nan_ranges": {"readings": _with_ranges(loop.readings, "hazards", _nan_ranges())},
    }[fault]
    if fault != "missing_sensor":  # that one is missing from the start
        assert loop.run_until(loop.editing), "never edited"
    resumed_before = _count(loop.logs, "editing resumed")
    loop.commands.clear()
    # Within its timeout (0.25 s) plus the fail-safe period; bounded generously, not timed.
    assert loop.run_until(lambda: loop.commands and _is_zero(loop.commands[-1]), 3.0, **faulty)
    assert loop.run_until(lambda: loop.status_says(cause, level), 3.0, **faulty), [
        s.message for s in loop.statuses[-3:]
    ]
    loop.run(0.5, **faulty)  # the fault persists: still zero, logged once
    assert all(_is_zero(command) for command in loop.commands[-5:])
    assert _count(loop.logs, f"fail-safe (zero velocity): {logged_as}") == 1, loop.logs
    assert loop.run_until(loop.editing, 5.0), "did not recover"
    assert loop.run_until(lambda: loop.status_says("editing", DiagnosticStatus.OK), 3.0)
    assert ros.spin_until(lambda: _count(loop.logs, "editing resumed") > resumed_before, 3.0)


def _count(logs: list[str], text: str) -> int:
    return sum(text in log for log in logs)


def _with_ranges(readings, group: str, ranges: np.ndarray):
    return contract.SensorReadings(
        **{**readings.__dict__, "ranges": {**readings.ranges, group: ranges.astype(np.float32)}}
    )


def _nan_ranges() -> np.ndarray:
    ranges = np.full(64, np.inf, dtype=np.float32)
    ranges[:40] = np.nan
    return ranges


def test_inference_failure_stops_the_robot(ros, checkpoint, tmp_path) -> None:
    """A checkpoint whose SE weights are NaN loads (shapes are right) but cannot infer."""
    tensors, metadata = load_checkpoint(checkpoint)
    broken = {
        name: torch.full_like(value, float("nan")) if name.startswith("se.") else value
        for name, value in tensors.items()
    }
    path = tmp_path / "nan_editor.safetensors"
    save_checkpoint(path, broken, metadata)
    loop = EditorLoop(ros, path)
    assert loop.run_until(
        lambda: loop.status_says("inference failed", DiagnosticStatus.ERROR), 5.0
    )
    assert loop.commands and all(_is_zero(command) for command in loop.commands[-5:])


@pytest.mark.parametrize("fault", [{"skip": ("imu",)}, {"proposal": (float("nan"), 0.0)}])
def test_the_hybrid_fails_safe_like_the_editor_and_says_which_layer_acted(
        ros, checkpoint, fault: dict) -> None:
    """With `backstop: true` a stale sensor or an invalid proposal still stops the robot
    with the cause named; /diagnostics counts each layer's edits."""
    loop = EditorLoop(ros, checkpoint, backstop=True, startup_timeout=0.0)
    assert loop.run_until(loop.editing), "never edited"

    def layers() -> dict[str, str]:
        return {value.key: value.value for status in loop.statuses[-1:]
                for value in status.values if value.key.endswith("acted")}

    assert loop.run_until(lambda: int(layers().get("editor_acted", 0)) > 0, 5.0), layers()
    assert {value.key: value.value for value in loop.statuses[-1].values}["backstop"] == "on"
    assert "backstop_acted" in layers()
    loop.commands.clear()
    assert loop.run_until(lambda: loop.commands and _is_zero(loop.commands[-1]), 3.0, **fault)
    cause = "older than 0.25 s on /imu" if "skip" in fault else "invalid proposal"
    assert loop.run_until(lambda: any(cause in s.message for s in loop.statuses[-3:]), 3.0,
                          **fault)
    assert loop.run_until(loop.editing, 5.0), "did not recover"


def test_an_invalid_backstop_setting_is_refused_naming_it(ros, checkpoint) -> None:
    with pytest.raises(ValueError, match="speed_step"):
        SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), backstop=True,
                                  **{"backstop.speed_step": 0.0}))


def test_enable_switches_to_pass_through_still_failing_safe(ros, checkpoint) -> None:
    loop = EditorLoop(ros, checkpoint)
    assert loop.run_until(loop.editing)
    helper = ros.nodes[-1]
    client = helper.create_client(SetBool, "/safety_editor/enable")
    assert client.wait_for_service(timeout_sec=5.0)

    def switch(on: bool) -> None:
        future = client.call_async(SetBool.Request(data=on))
        assert ros.spin_until(future.done, 5.0) and future.result().success

    switch(False)
    # Pass-through is the proposal as a normalized float32 action, converted back.
    unedited = contract.action_to_velocity("point", contract.velocity_to_action("point", *PROPOSAL))

    def passed() -> bool:
        return (loop.commands[-1].linear.x, loop.commands[-1].angular.z) == unedited

    assert loop.run_until(passed)
    assert loop.run_until(lambda: loop.status_says("pass-through", DiagnosticStatus.WARN))
    loop.commands.clear()
    stopped = lambda: loop.commands and _is_zero(loop.commands[-1])  # noqa: E731
    assert loop.run_until(stopped, 3.0, skip=("odom",))
    switch(True)
    assert loop.run_until(lambda: loop.editing() and not passed())


@pytest.mark.parametrize(
    ("make", "message"),
    [
        ("car", "robot: checkpoint has 'car', expected 'point'"),
        ("no_editor", "no safety editor (SE)"),
    ],
)
def test_unusable_checkpoint_is_refused_naming_the_problem(
    ros, checkpoint, tmp_path, make: str, message: str
) -> None:
    path = tmp_path / f"{make}.safetensors"
    # The checkpoint's own refusals (truncated, foreign, wrong layout...) are test_checkpoint's.
    if make == "car":
        save_initial_checkpoint(path, "CarGoal1", 0)
    else:
        save_initial_checkpoint(path, "PointGoal1", 0, algorithm="sac-lag")
    with pytest.raises(CheckpointError, match=_escaped(message)):
        SafetyEditor(**ros.kwargs(checkpoint=str(path)))


def _escaped(text: str) -> str:
    import re

    return re.escape(text)


def test_invalid_parameters_are_refused(ros, checkpoint) -> None:
    with pytest.raises(InvalidParameterValueException, match="sensor_timeout"):
        SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), sensor_timeout=-1.0))
    with pytest.raises(ValueError, match="unknown task 'PointGoal7'"):
        SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), task="PointGoal7"))
    with pytest.raises(ValueError, match="sync_proposals needs proposal_stamped"):
        SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), sync_proposals=True))
    with pytest.raises(ValueError, match="sync_proposals needs sensor_sync: stamp"):
        SafetyEditor(**ros.kwargs(
            checkpoint=str(checkpoint), sync_proposals=True, proposal_stamped=True,
            sensor_sync="latest",
        ))
    with pytest.raises(ValueError, match="sensor_sync must be stamp or latest, got 'exact'"):
        SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), sensor_sync="exact"))
    with pytest.raises(InvalidParameterValueException, match="control_rate"):
        SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), control_rate=-5.0))


def test_a_refused_editor_leaves_the_next_editors_logs_on_rosout(ros, checkpoint) -> None:
    """A refused node is destroyed at once: collecting it later must not take the /rosout
    publisher of the editor started after it (the logs a user reads the causes in)."""
    with pytest.raises(ValueError, match="unknown task") as refusal:
        SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint), task="PointGoal7"))
    loop = EditorLoop(ros, checkpoint)
    del refusal
    gc.collect()
    assert ros.spin_until(lambda: loop.editor.count_subscribers("/rosout") > 0, 5.0)
    for attempt in range(20):
        loop.editor.get_logger().warning(f"still on rosout {attempt}")
        if ros.spin_until(lambda: _count(loop.logs, "still on rosout") > 0, 0.25):
            break
    assert _count(loop.logs, "still on rosout") > 0


def test_a_full_observation_editor_subscribes_to_the_goal_lidar(ros, tmp_path) -> None:
    path = tmp_path / "paper.safetensors"
    save_initial_checkpoint(path, "PointGoal1", 0, editor_inputs="full")
    editor = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(path))))
    assert editor.get_subscriptions_info_by_topic("/scan/goal")


def test_the_executable_exits_nonzero_with_the_mismatch(tmp_path) -> None:
    path = tmp_path / "car.safetensors"
    save_initial_checkpoint(path, "CarGoal1", 0)
    result = subprocess.run(
        [sys.executable, "-m", "seditor_ros.nodes.safety_editor",
         "--ros-args", "-p", f"checkpoint:={path}", "-p", "task:=PointGoal1"],
        capture_output=True, text=True, timeout=60,
    )
    assert result.returncode == 1
    assert "refusing to start" in result.stderr
    assert "robot: checkpoint has 'car', expected 'point'" in result.stderr


def test_qos_and_parameter_descriptions(ros, checkpoint) -> None:
    """Sensors best effort in, cmd_vel reliable depth 1 out; every parameter described."""
    from rclpy.qos import ReliabilityPolicy

    editor = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint))))
    (publisher,) = editor.get_publishers_info_by_topic("/cmd_vel")
    assert publisher.qos_profile.reliability == ReliabilityPolicy.RELIABLE
    assert editor.commands.publisher.qos_profile.depth == 1  # depth is not in the graph info
    for topic in ("/scan/hazards", "/imu", "/odom", "/magnetic_field"):
        (subscription,) = editor.get_subscriptions_info_by_topic(topic)
        assert subscription.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert not editor.get_subscriptions_info_by_topic("/scan/goal")  # a drop-in editor
    names = [name for name in editor.get_parameters_by_prefix("") if name != "use_sim_time"]
    assert len(names) >= 10
    for descriptor in editor.describe_parameters(names):
        # Only the hard limits after the edit and `enabled` may change at run time.
        assert descriptor.description, descriptor.name
        settable = (*LIMIT_PARAMETERS, "enabled")
        assert descriptor.read_only == (descriptor.name not in settable), descriptor.name


def test_queued_proposals_older_than_the_timeout_are_dropped_unedited(ros, checkpoint) -> None:
    """After a stall DDS hands over a backlog: what was received more than proposal_timeout
    ago is not executed (and does not count as a live proposal)."""
    loop = EditorLoop(ros, checkpoint)
    assert loop.run_until(loop.editing)
    editor, edits = loop.editor, loop.editor.status.edits
    late = {"received_timestamp": time.time_ns() - 10**9}  # received 1 s ago
    editor.on_proposal(Twist(linear=_x(0.1)), late)
    assert editor.status.edits == edits and editor.status.stale_proposals_dropped == 1
    editor.on_proposal(Twist(linear=_x(0.1)), {"received_timestamp": time.time_ns()})
    assert editor.status.edits == edits + 1
    assert loop.run_until(lambda: any(
        value.key == "stale_proposals_dropped" and value.value == "1"
        for status in loop.statuses[-3:] for value in status.values))


def test_nav2s_stamped_switch_makes_both_sides_stamped(ros, checkpoint) -> None:
    editor = ros.add(SafetyEditor(**ros.kwargs(
        checkpoint=str(checkpoint), enable_stamped_cmd_vel=True)))
    assert editor.stamped
    (subscription,) = editor.get_subscriptions_info_by_topic("/cmd_vel_proposal")
    assert subscription.topic_type == "geometry_msgs/msg/TwistStamped"


def test_hard_limits_change_at_run_time_validated_and_are_named_when_they_clip(
    ros, checkpoint
) -> None:
    from rclpy.parameter import Parameter

    loop = EditorLoop(ros, checkpoint)
    editor = loop.editor
    loop.editor.enabled = False  # pass-through: the limit alone shapes the command
    assert loop.run_until(lambda: loop.commands and loop.commands[-1].linear.x > 0.4)
    result = editor.set_parameters([Parameter("max_linear_speed", value=0.2)])[0]
    assert result.successful
    assert loop.run_until(lambda: loop.commands[-1].linear.x == pytest.approx(0.2, abs=1e-6))
    assert loop.run_until(lambda: any(
        value.key == "limits_clipped" and "max_linear_speed" in value.value
        for status in loop.statuses[-3:] for value in status.values))
    refused = editor.set_parameters([Parameter("max_angular_speed", value=float("nan"))])[0]
    assert not refused.successful and "max_angular_speed" in refused.reason
    assert editor.limits.max_angular_speed == contract.ROBOTS["point"].omega_max
    read_only = editor.set_parameters([Parameter("proposal_timeout", value=1.0)])[0]
    assert not read_only.successful


def test_stamped_proposals_that_match_no_sensor_set_stop_the_robot(ros, checkpoint) -> None:
    """sync_proposals, but the proposer stamps on another clock (1 ms off every set): the
    proposals are fresh yet none is ever executed. Silence would leave the base running on
    its last command: the editor publishes zero and names the cause."""
    editor = ros.add(SafetyEditor(**ros.kwargs(
        checkpoint=str(checkpoint), sensor_sync="stamp", proposal_stamped=True,
        sync_proposals=True, stamped=True,
    )))
    helper = ros.helper_node()
    source = SensorSource(helper, LAYOUT)
    proposals = helper.create_publisher(TwistStamped, "cmd_vel_proposal", 10)
    commands: list[TwistStamped] = []
    helper.create_subscription(TwistStamped, "cmd_vel", commands.append, 10)
    readings = random_readings(LAYOUT, np.random.default_rng(2))
    for _ in range(50):
        stamp_ns = source.publish(readings)
        message = TwistStamped()
        message.header.stamp = conversions.ns_to_stamp(stamp_ns + 1_000_000)
        message.twist.linear.x = 0.3
        proposals.publish(message)
        ros.spin_for(0.02)
    assert [c.kind for c in editor.failsafe.causes] == ["proposal_unmatched"]
    assert commands and all(_is_zero(command.twist) for command in commands)
    assert editor.status.edits == 0
