"""CommandShield: the node both shields share (safety_editor, rule_shield).

sensors + cmd_vel_proposal -> edit -> cmd_vel, failing safe to zero. For each proposal â
the node takes the stacked observation of the latest sensor set, or of the set with the
proposal's stamp (`sync_proposals`, lockstep), assembled by the contract's code as in
training (sets: see sensor_inputs, `sensor_sync`), asks its subclass for the edit and
publishes it as a velocity command. A steady-clock timer publishes zero velocity whenever
an input is missing, stale or invalid or the edit fails; each cause is logged once per
episode of failure and reported on /diagnostics (the fail-safe state machine and the
diagnostics contents are rclpy-free, in failsafe.py). `~/enable` switches to pass-through.

A shield is a plain node by default: it loads what it edits with and starts editing as it
is built. Combined with lifecycle.LifecycleShield it is a managed node whose transitions
call the same steps: configure = `open` (load, create topics), activate = `activate`,
deactivate = `deactivate` (zero velocity, then silence), cleanup and shutdown = `close`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from builtin_interfaces.msg import Time
from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue
from geometry_msgs.msg import Twist, TwistStamped
from rcl_interfaces.msg import SetParametersResult
from rclpy.clock import Clock, ClockType
from rclpy.lifecycle import LifecycleNode
from rclpy.node import Node
from rclpy.parameter import Parameter
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import SetBool

from seditor_ros import contract
from seditor_ros.nodes import common, conversions
from seditor_ros.nodes.failsafe import ERROR, Cause, FailSafe, ShieldStatus
from seditor_ros.nodes.limits import LIMIT_DESCRIPTIONS, LIMIT_PARAMETERS, CommandLimits
from seditor_ros.nodes.sensor_inputs import (
    SensorInputs,
    SensorSet,
    StampMatcher,
    declare_sensor_settings,
    sensor_parameters,
)

PENDING_LIMIT = 8
"""Stamped proposals waiting for their sensor set, and recent sets kept for matching."""

PROPOSAL_QUEUE_DEPTH = 100
"""Proposals DDS keeps while a callback is late. A host may stall a process for tens of
ms (measured on the 2-core CI VM: 50-100 ms often, 240 ms once); at 500 Hz, 100 proposals
bridge 200 ms without dropping any. The backlog is edited in order (the last command wins),
except proposals received longer than proposal_timeout ago, which are dropped unedited."""

COMMAND_QOS = QoSProfile(depth=1, reliability=ReliabilityPolicy.RELIABLE)
"""cmd_vel: reliable, only the newest command matters."""

STAMPED_HINT = " (set proposal_stamped, or Nav2's enable_stamped_cmd_vel, to match)"


def _type_name(message_type: type) -> str:
    """The graph's name of a message class, e.g. geometry_msgs/msg/Twist."""
    return f"{message_type.__module__.split('.')[0]}/msg/{message_type.__name__}"

@dataclass(frozen=True)
class Proposal:
    action: np.ndarray
    stamp: Time | None
    """Header stamp of a TwistStamped proposal (None for Twist)."""
    arrival: float


PROPOSAL_TIMEOUT = common.ParameterSpec(
    "proposal_timeout", 0.25, "Seconds after which the proposal counts as stale", minimum=1e-3,
)
FAILSAFE_RATE = common.ParameterSpec(
    "failsafe_rate", 20.0, "Hz at which zero velocity is published while failing safe",
    minimum=0.1, maximum=1000.0,
)
DIAGNOSTICS_RATE = common.ParameterSpec(
    "diagnostics_rate", 2.0, "Hz of /diagnostics status (with the latest edit)",
    minimum=0.01, maximum=100.0,
)
STARTUP_TIMEOUT = common.ParameterSpec(
    "startup_timeout", 5.0,
    "Seconds after activation in which missing inputs are logged at INFO (they are still "
    "on /diagnostics and still stop the robot); ends early at the first command",
    minimum=0.0,
)
STUCK_WARNING_TIME = common.ParameterSpec(
    "stuck_warning_time", 3.0,
    "Seconds the shield may hold the command at zero while proposals ask to move before "
    "/diagnostics says WARN (stuck)",
    minimum=0.1,
)
ENABLED = common.ParameterSpec(
    "enabled", True, "Edit (false: pass-through, still fail-safe); ~/enable sets it too",
    read_only=False,
)
STAMPED = common.ParameterSpec(
    "stamped", False, "Publish cmd_vel as TwistStamped (ros2_control) not Twist"
)
PROPOSAL_STAMPED = common.ParameterSpec(
    "proposal_stamped", False, "cmd_vel_proposal is TwistStamped, not Twist"
)
ENABLE_STAMPED_CMD_VEL = common.ParameterSpec(  # Nav2's name (velocity_smoother and co.)
    "enable_stamped_cmd_vel", False,
    "Nav2's name: true makes both cmd_vel_proposal and cmd_vel TwistStamped",
)
SYNC_PROPOSALS = common.ParameterSpec(
    "sync_proposals", False,
    "Edit a TwistStamped proposal with the sensor set of the same stamp, waiting for it "
    "(lockstep with utility_maker); false: with the latest sensor set",
)
FRAME_ID = common.ParameterSpec(
    "frame_id", "base_link", "header.frame_id of TwistStamped commands"
)


def limit_parameters(robot: str | contract.TaskLayout) -> list[common.ParameterSpec]:
    """The hard limits after the shield, defaults from the trained robot."""
    defaults = CommandLimits.trained_robot(robot)
    return [common.ParameterSpec(name, float(getattr(defaults, name)), description,
                                 minimum=0.0, read_only=False)
            for name, description in LIMIT_DESCRIPTIONS.items()]


TYPE_CHECK_PERIOD = 1.0
"""s between graph queries for publishers of another message type on a silent input."""


class CommandShield(Node):
    """Subclasses implement `shield_parameters` (their own parameters), `load_shield` (load
    what they edit with, raising with the reason if it cannot be used; return the layout of
    the observation `edit` reads), `release_shield` and `edit`."""

    SUMMARY = "A command shield: cmd_vel_proposal + sensors -> cmd_vel."
    """What --help says the node does."""

    def __init__(self, name: str, **node_kwargs) -> None:
        super().__init__(name, **node_kwargs)
        try:
            self.set_up()
        except BaseException:
            # Refused (a bad parameter or checkpoint): destroy the half-built node now. Left to
            # the garbage collector, its end would take down the /rosout publisher of the next
            # node of this name, whose logs would then vanish.
            self.destroy_node()
            raise

    @classmethod
    def parameters(cls, layout: contract.TaskLayout) -> list[common.ParameterSpec]:
        """Every parameter after `task`, in declaration order (also what --help prints)."""
        return [
            *sensor_parameters(layout), PROPOSAL_TIMEOUT, FAILSAFE_RATE, DIAGNOSTICS_RATE,
            STARTUP_TIMEOUT, STUCK_WARNING_TIME, ENABLED, STAMPED, PROPOSAL_STAMPED,
            ENABLE_STAMPED_CMD_VEL, SYNC_PROPOSALS, FRAME_ID, *limit_parameters(layout),
            *cls.shield_parameters(layout),
        ]

    @classmethod
    def main(cls, args: list[str] | None = None,
             refusals: tuple[type[Exception], ...] = ()) -> int:
        """Run the node as its console script does (--help lists the parameters)."""
        return common.run_node(
            cls, args, refusals=refusals, summary=cls.SUMMARY,
            parameters=lambda: [*common.TASK_PARAMETERS, *cls.parameters(common.DEFAULT_LAYOUT)],
        )

    def set_up(self) -> None:
        """Declare and check every parameter; a plain node also opens and activates."""
        self.layout = common.declare_task(self)
        self.sensor_settings = declare_sensor_settings(self, self.layout)
        self.proposal_timeout = common.declare(self, PROPOSAL_TIMEOUT)
        self.failsafe_rate = common.declare(self, FAILSAFE_RATE)
        self.diagnostics_rate = common.declare(self, DIAGNOSTICS_RATE)
        self.startup_timeout = common.declare(self, STARTUP_TIMEOUT)
        self.stuck_warning_time = common.declare(self, STUCK_WARNING_TIME)
        self.enabled = common.declare(self, ENABLED)
        self.stamped = common.declare(self, STAMPED)
        self.proposal_stamped = common.declare(self, PROPOSAL_STAMPED)
        if common.declare(self, ENABLE_STAMPED_CMD_VEL):
            self.stamped = self.proposal_stamped = True
        self.sync_proposals = common.declare(self, SYNC_PROPOSALS)
        self.frame_id = common.declare(self, FRAME_ID)
        self.limits = CommandLimits.trained_robot(self.layout)
        for spec in limit_parameters(self.layout):
            value = common.declare(self, spec)
            setattr(self.limits, spec.name, value)
            self.warn_if_above_the_robot(spec.name, value)
        self.add_on_set_parameters_callback(self.on_set_parameters)
        if self.sync_proposals and not self.proposal_stamped:
            raise ValueError("sync_proposals needs proposal_stamped: true (Twist has no stamp)")
        if self.sync_proposals and self.sensor_settings.sync != "stamp":
            raise ValueError("sync_proposals needs sensor_sync: stamp (sets of one stamp)")
        self.declare_shield()
        self.opened = False
        self.active = False
        if not isinstance(self, LifecycleNode):
            self.open()
            self.activate()

    # --- what a shield defines -------------------------------------------------------

    @classmethod
    def shield_parameters(cls, layout: contract.TaskLayout) -> (
        list[common.ParameterSpec]
    ):
        """The shield's own parameters."""
        return []

    def declare_shield(self) -> None:
        """Declare shield_parameters (a subclass reads them in load_shield)."""
        for spec in self.shield_parameters(self.layout):
            common.declare(self, spec)

    def load_shield(self) -> contract.TaskLayout:
        """Load what the shield edits with (raising with the reason if it cannot be used)
        and return the layout of the observation `edit` reads."""
        raise NotImplementedError

    def release_shield(self) -> None:
        """Drop what `load_shield` loaded."""

    def edit(self, observation: np.ndarray, proposal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(executed action a, the edit's own output) for one stacked observation and one
        normalized proposal, both float32 (2,)."""
        raise NotImplementedError

    def shield_values(self) -> list[tuple[str, str]]:
        """The shield's own /diagnostics key/value pairs (e.g. which layer acted)."""
        return []

    # --- life cycle -------------------------------------------------------------------

    def open(self) -> None:
        """Load the shield and create its topics and service (lifecycle: configure)."""
        layout = self.load_shield()
        self.status = ShieldStatus(stuck_after=self.stuck_warning_time)
        self.latest_set: SensorSet | None = None
        self.matcher = StampMatcher(PENDING_LIMIT)
        # Only what the shield reads: no scan/goal for a drop-in editor.
        self.sensors = SensorInputs(
            self, layout, self.sensor_settings, self.on_sensor_set, self.on_invalid_sensors
        )
        self.proposal_type = TwistStamped if self.proposal_stamped else Twist
        self.proposal_subscription = self.create_subscription(
            self.proposal_type, "cmd_vel_proposal", self.on_proposal, PROPOSAL_QUEUE_DEPTH,
        )
        self.failsafe = FailSafe(self.sensor_settings.timeout, self.proposal_timeout,
                                 self.proposal_subscription.topic_name)
        self.next_type_check = 0.0
        self.commands = common.VelocityPublisher(
            self, "cmd_vel", self.layout, self.stamped, self.frame_id, COMMAND_QOS
        )
        self.diagnostics_publisher = self.create_publisher(DiagnosticArray, "/diagnostics", 10)
        self.enable_service = self.create_service(SetBool, "~/enable", self.on_enable)
        self.opened = True

    def activate(self) -> None:
        """Start editing and the fail-safe (lifecycle: activate)."""
        # Steady clock: the fail-safe must tick even when sim time stands still.
        steady = Clock(clock_type=ClockType.STEADY_TIME)
        self.timers_while_active = [
            self.create_timer(1.0 / self.failsafe_rate, self.on_failsafe_tick, clock=steady),
            self.create_timer(1.0 / self.diagnostics_rate, self.publish_diagnostics,
                              clock=steady),
        ]
        self.active = True
        self.starting_until = time.monotonic() + self.startup_timeout
        self.get_logger().info(
            f"active: editing {self.proposal_subscription.topic_name} into "
            f"{self.commands.publisher.topic_name}"
        )

    def deactivate(self) -> None:
        """Stop the robot once, then stop editing: proposals are ignored (lifecycle:
        deactivate)."""
        self.active = False
        for timer in self.timers_while_active:
            self.destroy_timer(timer)
        self.publish_zero(None)
        self.publish_diagnostics()
        self.get_logger().info("inactive: published zero velocity; proposals are ignored")

    def close(self) -> None:
        """Stop if active, then release the shield, topics and service (lifecycle: cleanup,
        shutdown)."""
        if self.active:
            self.deactivate()
        if not self.opened:
            return
        self.sensors.destroy(self)
        self.destroy_subscription(self.proposal_subscription)
        self.commands.destroy()
        self.destroy_publisher(self.diagnostics_publisher)
        self.destroy_service(self.enable_service)
        self.release_shield()
        self.opened = False

    # --- inputs ---------------------------------------------------------------------

    def on_sensor_set(self, sensor_set: SensorSet) -> None:
        self.failsafe.invalid_sensors = None
        self.latest_set = sensor_set
        proposal = self.matcher.add_set(sensor_set)
        if proposal is not None and time.monotonic() - proposal.arrival <= self.proposal_timeout:
            self.process(proposal, sensor_set)

    def on_invalid_sensors(self, problem: str) -> None:
        self.failsafe.invalid_sensors = problem
        self.evaluate(time.monotonic())

    def on_proposal(self, message: Twist | TwistStamped, info: dict) -> None:
        if not self.active:
            return
        # After a stall the queue holds old proposals: the robot must not execute them late.
        waited = (time.time_ns() - info["received_timestamp"]) * 1e-9
        if waited > self.proposal_timeout:
            self.status.stale_proposals_dropped += 1
            return
        now = time.monotonic()
        stamp = message.header.stamp if isinstance(message, TwistStamped) else None
        try:
            action = conversions.action_from_twist(
                self.layout, conversions.twist_of(message)
            )
        except ValueError as error:
            self.failsafe.invalid_proposal = str(error)
            self.evaluate(now)
            self.publish_zero(stamp)
            return
        self.failsafe.invalid_proposal = None
        self.failsafe.last_proposal_time = now
        proposal = Proposal(action, stamp, now)
        if not self.sync_proposals:
            self.process(proposal, self.latest_set)
            return
        # DDS may deliver the proposal before the sensors of its stamp: then it waits.
        sensor_set = self.matcher.add_proposal(conversions.stamp_to_ns(stamp), proposal)
        if sensor_set is not None:
            self.process(proposal, sensor_set)
        elif self.failsafe.unmatched_since is None:
            self.failsafe.unmatched_since = now

    def on_set_parameters(self, parameters: list[Parameter]) -> SetParametersResult:
        """Run-time changes of the hard limits and `enabled`, validated; everything else
        is read-only."""
        problems = [CommandLimits.check(p.name, p.value) for p in parameters
                    if p.name in LIMIT_PARAMETERS]
        problems += [f"enabled must be a bool, got {p.value!r}" for p in parameters
                     if p.name == ENABLED.name and not isinstance(p.value, bool)]
        problems = [problem for problem in problems if problem is not None]
        if problems:
            return SetParametersResult(successful=False, reason="; ".join(problems))
        for parameter in parameters:
            if parameter.name in LIMIT_PARAMETERS:
                setattr(self.limits, parameter.name, parameter.value)
                self.get_logger().info(f"{parameter.name} set to {parameter.value:g}")
                self.warn_if_above_the_robot(parameter.name, parameter.value)
            elif parameter.name == ENABLED.name and parameter.value != self.enabled:
                self.enabled = parameter.value
                self.get_logger().info(
                    "editing enabled" if self.enabled else "editing disabled: pass-through"
                )
                if self.opened:
                    self.publish_diagnostics()
        return SetParametersResult(successful=True)

    def warn_if_above_the_robot(self, name: str, value: float) -> None:
        warning = self.limits.above_the_robot(name, value)
        if warning is not None:
            self.get_logger().warn(warning)

    def on_enable(self, request: SetBool.Request, response: SetBool.Response) -> (
        SetBool.Response
    ):
        # Through the parameter, so `ros2 param get ... enabled` says what the node does.
        result = self.set_parameters([Parameter(ENABLED.name, value=request.data)])[0]
        response.success = result.successful
        response.message = (
            ("editing enabled" if self.enabled else "editing disabled: pass-through")
            if result.successful else result.reason
        )
        return response

    # --- editing --------------------------------------------------------------------

    def process(self, proposal: Proposal, sensor_set: SensorSet | None) -> None:
        """Edit one proposal with one sensor set and publish the command (or zero)."""
        if not self.active:
            return
        self.failsafe.unmatched_since = None  # this proposal has its set (or needs none)
        causes = [cause for cause in self.evaluate(time.monotonic())
                  if cause.kind != "inference_error"]  # inference is retried each proposal
        if causes or sensor_set is None:
            self.publish_zero(proposal.stamp)
            return
        if self.enabled:
            try:
                action, delta = self.edit(sensor_set.observation, proposal.action)
                if not np.isfinite(action).all():
                    raise ValueError(f"non-finite edited action {action.tolist()}")
            except Exception as error:  # any failure of the policy must stop the robot
                self.failsafe.inference_error = f"{type(error).__name__}: {error}"
                self.evaluate(time.monotonic())
                self.publish_zero(proposal.stamp)
                return
            self.failsafe.inference_error = None
        else:
            action, delta = proposal.action, np.zeros_like(proposal.action)
        action, clipped = self.limits.apply(action, time.monotonic())
        self.publish_command(action, proposal.stamp)
        now = time.monotonic()
        self.starting_until = min(self.starting_until, now)  # the first command ends start-up
        self.status.record_command(
            proposal.action, action, delta, clipped, now - proposal.arrival, now
        )

    def publish_command(self, action: np.ndarray, stamp: Time | None) -> None:
        self.commands.publish(action, stamp)

    def publish_zero(self, stamp: Time | None) -> None:
        self.publish_command(np.zeros(2, dtype=np.float32), stamp)
        self.limits.stopped(time.monotonic())  # stops are immediate, never ramped
        self.status.failsafe_commands += 1

    # --- fail-safe and diagnostics --------------------------------------------------

    def on_failsafe_tick(self) -> None:
        now = time.monotonic()
        if self.status.became_stuck(now):
            self.get_logger().warn(self.status.stuck_text(now))
            self.publish_diagnostics()
        if self.evaluate(now):
            self.publish_zero(None)

    def evaluate(self, now: float) -> list[Cause]:
        """Current causes; logs each new kind once and publishes diagnostics on a change."""
        health = self.sensors.health(now)
        if now >= self.next_type_check and (
            health.missing or health.stale or self.failsafe.proposal_silent(now)
        ):
            self.next_type_check = now + TYPE_CHECK_PERIOD
            self.failsafe.type_mismatches = self.type_mismatches()
        starting = now < self.starting_until
        if not starting and self.failsafe.starting:
            # Start-up is over: causes still there are logged again, at their level.
            self.failsafe.active_kinds = set()
        self.failsafe.starting = starting
        evaluation = self.failsafe.evaluate(now, health)
        for cause in evaluation.new:
            # Three call sites: rclpy keys a log call's severity by its source line.
            if starting:
                self.get_logger().info(f"waiting for inputs (zero velocity): {cause.text}")
            elif cause.level == ERROR:
                self.get_logger().error(f"fail-safe (zero velocity): {cause.text}")
            else:
                self.get_logger().warn(f"fail-safe (zero velocity): {cause.text}")
        if evaluation.recovered:
            self.get_logger().info("inputs valid again: editing resumed")
        if evaluation.changed:
            self.publish_diagnostics()
        return evaluation.causes

    def type_mismatches(self) -> list[str]:
        """Inputs whose publishers send another message type than this node subscribes
        (DDS never matches them: the input just looks silent)."""
        expected = {self.proposal_subscription.topic_name: self.proposal_type}
        expected.update(zip(self.sensors.topic_names, self.sensors.message_types, strict=True))
        problems = []
        for topic, message_type in expected.items():
            wanted = _type_name(message_type)
            sent = sorted({info.topic_type for info in self.get_publishers_info_by_topic(topic)}
                          - {wanted})
            if sent:
                hint = STAMPED_HINT if topic == self.proposal_subscription.topic_name else ""
                problems.append(f"{topic} is published as {', '.join(sent)}, this node "
                                f"subscribes {wanted}{hint}")
        return problems

    def publish_diagnostics(self) -> None:
        level, message = self.status.summary(
            self.failsafe.causes, self.enabled, self.active, time.monotonic()
        )
        values = self.status.values(self.enabled, self.sensor_settings.sync)
        values += self.shield_values()
        status = DiagnosticStatus(
            level=level,
            name=f"{self.get_name()}: command shield",
            message=message,
            hardware_id=self.get_parameter("task").value,
            values=[KeyValue(key=key, value=value) for key, value in values],
        )
        array = DiagnosticArray(status=[status])
        array.header.stamp = self.get_clock().now().to_msg()
        self.diagnostics_publisher.publish(array)
