"""Faults. The simulated robot (bridge) restarted under a running editor. The editor
killed with SIGKILL while sensors and the proposer keep running, then restarted: meanwhile
the robot receives nothing from it (the base's own command timeout must stop it:
sim_bridge's realtime mode zero-holds after its timeout, test_bridge); the restarted editor
rebuilds its state from the live topics and edits again (whether its first command is a
fail-safe zero or already an edit depends on which arrives first: its timer or a complete
set of inputs). Sim time (/clock) jumping 10 s back and 100 s ahead under an editor with
use_sim_time: it keeps commanding the robot, within its limits, and edits the new inputs."""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import pytest
from geometry_msgs.msg import Twist, TwistStamped, Vector3
from rosgraph_msgs.msg import Clock
from test_nodes_support import (
    RosHarness,
    SensorSource,
    over_ros,
    random_checkpoint,
    random_readings,
)

from seditor_ros import contract
from seditor_ros.nodes import conversions

LAYOUT = contract.layout_for_task("PointGoal1")


def start_editor(checkpoint) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "seditor_ros.nodes.safety_editor", "--ros-args",
         "-p", f"checkpoint:={checkpoint}", "-p", "sensor_sync:=latest"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
    )


def test_a_killed_editor_sends_nothing_and_a_restarted_one_edits_again(tmp_path) -> None:
    checkpoint = random_checkpoint(tmp_path)
    ros = RosHarness()
    process = start_editor(checkpoint)
    try:
        helper = ros.helper_node()
        source = SensorSource(helper, LAYOUT)
        proposals = helper.create_publisher(Twist, "cmd_vel_proposal", 10)
        arrivals: list[tuple[float, Twist]] = []
        helper.create_subscription(
            Twist, "cmd_vel", lambda m: arrivals.append((time.monotonic(), m)), 10
        )
        readings = random_readings(LAYOUT, np.random.default_rng(0))
        proposal = Twist(linear=Vector3(x=0.5), angular=Vector3(z=0.3))

        def run(seconds: float) -> None:
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                source.publish(readings)
                proposals.publish(proposal)
                ros.spin_for(0.02)

        def editing_since(moment: float) -> bool:
            return any(t > moment and m.linear.x != 0.0 for t, m in arrivals)

        start = time.monotonic()
        deadline = start + 60.0
        while not editing_since(start) and time.monotonic() < deadline:
            run(0.2)
        assert editing_since(start), "the editor never edited"

        process.send_signal(signal.SIGKILL)
        process.wait(timeout=10)
        killed = time.monotonic()
        run(1.0)
        # In flight when it died at most; then nothing at all.
        assert not [t for t, _ in arrivals if t > killed + 0.2]

        restarted = time.monotonic()
        process = start_editor(checkpoint)
        deadline = restarted + 60.0
        while not editing_since(restarted) and time.monotonic() < deadline:
            run(0.2)
        assert editing_since(restarted), "the restarted editor never edited"
    finally:
        ros.close()
        process.kill()
        process.wait(timeout=10)


def test_the_bridge_restarted_under_a_running_editor(ros, checkpoint) -> None:
    """The simulated robot (realtime bridge) goes away and comes back: the editor stops the
    robot within its sensor timeout, naming the silent topics, and edits the new robot's
    sensors (a fresh frame stack after the gap) once it is back."""
    from seditor_ros.nodes.safety_editor import SafetyEditor
    from seditor_ros.nodes.utility_maker import UtilityMaker
    from sim_bridge.bridge_node import SimBridge

    bridge = ros.add(SimBridge(**ros.kwargs(mode="realtime", seed=3)))
    ros.add(UtilityMaker(**ros.kwargs(checkpoint=str(checkpoint))))
    editor = ros.add(SafetyEditor(**ros.kwargs(checkpoint=str(checkpoint))))
    commands: list[Twist] = []
    ros.helper_node().create_subscription(Twist, "cmd_vel", commands.append, 10)

    def editing() -> bool:
        return bool(commands) and commands[-1].linear.x != 0.0 and not editor.failsafe.causes

    assert ros.spin_until(
        lambda: editing() and editor.status.edits > 10, 20.0
    ), editor.failsafe.causes
    ros.executor.remove_node(bridge)
    ros.nodes.remove(bridge)
    bridge.destroy_node()
    assert ros.spin_until(lambda: any("older than 0.25 s" in c.text
                                      for c in editor.failsafe.causes)
                          and commands[-1].linear.x == 0.0, 5.0), editor.failsafe.causes
    edits = editor.status.edits
    ros.add(SimBridge(**ros.kwargs(mode="realtime", seed=4)))
    assert ros.spin_until(
        lambda: editing() and editor.status.edits > edits + 10, 20.0
    ), editor.failsafe.causes


SECOND = 1_000_000_000
CLOCK_JUMPS = (("running", 0), ("10 s back", -10 * SECOND), ("100 s ahead", 100 * SECOND))
"""Phases of sim time: each starts with the jump, then runs on with its own readings."""
PHASE_SECONDS = 1.0


@dataclass(frozen=True)
class Arrival:
    received: float
    """Monotonic time the robot received the command."""
    phase: int
    stamp_ns: int
    action: np.ndarray


class SimTimeRobot:
    """A simulator on sim time, as Gazebo or the bridge publish it: every 20 ms of wall time
    /clock advances one control period, then a sensor set stamped with it, then a proposal
    (stamped with it too when TwistStamped); records every cmd_vel the robot receives."""

    def __init__(self, ros: RosHarness, stamped_proposals: bool) -> None:
        self.ros = ros
        node = ros.helper_node("sim_time_robot")
        self.source = SensorSource(node, LAYOUT)
        self.clock = node.create_publisher(Clock, "/clock", 10)
        self.stamped_proposals = stamped_proposals
        self.proposals = node.create_publisher(
            TwistStamped if stamped_proposals else Twist, "cmd_vel_proposal", 10
        )
        self.proposal = Twist(linear=Vector3(x=0.5), angular=Vector3(z=0.3))
        self.now_ns = 1000 * SECOND  # far enough from 0 for a jump back
        self.phase = 0
        self.phase_clock: list[tuple[int, int]] = []
        """Each phase's first and last sim time."""
        self.arrivals: list[Arrival] = []
        node.create_subscription(TwistStamped, "cmd_vel", self.on_command, 10)

    def on_command(self, message: TwistStamped) -> None:
        twist = message.twist
        values = [getattr(vector, axis) for vector in (twist.linear, twist.angular)
                  for axis in "xyz"]
        spec = contract.ROBOTS[LAYOUT.robot]
        assert np.isfinite(values).all() and values[1:5] == [0.0] * 4, twist
        assert abs(twist.linear.x) <= spec.v_max and abs(twist.angular.z) <= spec.omega_max
        self.arrivals.append(Arrival(
            time.monotonic(), self.phase, conversions.stamp_to_ns(message.header.stamp),
            conversions.action_from_twist(LAYOUT.robot, twist),
        ))

    def run_phase(self, jump_ns: int, readings: contract.SensorReadings, seconds: float,
                  until: Callable[[], bool]) -> None:
        """Jump, then run for `seconds`, and on until `until()` (at most 20 s more)."""
        self.phase = len(self.phase_clock)
        self.now_ns += jump_ns
        first = self.now_ns
        start = time.monotonic()
        while time.monotonic() < start + seconds or (
            not until() and time.monotonic() < start + seconds + 20.0
        ):
            self.clock.publish(Clock(clock=conversions.ns_to_stamp(self.now_ns)))
            self.source.publish(readings, stamp_ns=self.now_ns)
            if self.stamped_proposals:
                message = TwistStamped(twist=self.proposal)
                message.header.stamp = conversions.ns_to_stamp(self.now_ns)
                self.proposals.publish(message)
            else:
                self.proposals.publish(self.proposal)
            self.ros.spin_for(0.02)
            self.now_ns += 20_000_000
        self.phase_clock.append((first, self.now_ns))

    def summary(self, expected: list[np.ndarray]) -> list[str]:
        """Per phase so far: edits as expected, other edits, zeros, the longest run of
        zeros."""
        lines = []
        for phase, ((name, _), edit) in enumerate(zip(CLOCK_JUMPS, expected, strict=False)):
            arrivals = [a for a in self.arrivals if a.phase == phase]
            zeros = [a for a in arrivals if not a.action.any()]
            as_expected = [a for a in arrivals if np.array_equal(a.action, edit)]
            longest, run_start = 0.0, None
            for arrival in arrivals:
                if arrival.action.any():
                    run_start = None
                    continue
                run_start = arrival.received if run_start is None else run_start
                longest = max(longest, arrival.received - run_start)
            lines.append(
                f"{name}: {len(arrivals)} commands, {len(as_expected)} the policy's edit of "
                f"the phase's inputs, {len(arrivals) - len(as_expected) - len(zeros)} other "
                f"edits, {len(zeros)} zeros (longest run {longest:.3f} s)"
            )
        return lines


@pytest.mark.parametrize("sync", ["latest", "stamp"])
def test_sim_time_jumping_back_and_ahead_keeps_the_robot_commanded(ros, checkpoint, sync):
    """The editor on use_sim_time, with /clock and the sensor stamps jumping 10 s back (a
    simulator reset) and 100 s ahead. latest: Twist proposals, sets of the newest messages;
    stamp: the lockstep wiring, each TwistStamped proposal edited with the set of its
    stamp. The fail-safe and the frame timer run on the steady clock, so the robot keeps
    getting commands throughout, each within its limits; once a phase's readings fill the
    frame stack, its commands are the policy's edit of them, stamped with the new time."""
    from seditor_ros.nodes.safety_editor import SafetyEditor

    parameters = {"checkpoint": str(checkpoint), "use_sim_time": True, "stamped": True}
    if sync == "stamp":
        parameters.update(sensor_sync="stamp", sync_proposals=True, proposal_stamped=True)
    editor = ros.add(SafetyEditor(**ros.kwargs(**parameters)))
    robot = SimTimeRobot(ros, stamped_proposals=sync == "stamp")
    policy = editor.policy
    proposal = conversions.action_from_twist(LAYOUT.robot, robot.proposal)
    expected = []
    for phase, (_, jump_ns) in enumerate(CLOCK_JUMPS):
        readings = random_readings(LAYOUT, np.random.default_rng(phase + 1))
        frame = contract.frame_from_readings(policy.editor_layout, readings)
        observation = np.tile(frame, policy.editor_layout.frame_stack)
        expected.append(over_ros(policy.edit(observation, proposal)[0], LAYOUT.robot))

        def edited(phase: int = phase) -> bool:
            return bool(robot.arrivals) and np.array_equal(robot.arrivals[-1].action,
                                                           expected[phase])

        robot.run_phase(jump_ns, readings, PHASE_SECONDS, until=edited)
        assert edited(), robot.summary(expected)
        first, last = robot.phase_clock[phase]
        assert first <= robot.arrivals[-1].stamp_ns <= last, (robot.arrivals[-1], first, last)
    # Each phase's edit moves the robot, and differs from the others': new inputs edited.
    assert all(edit.any() for edit in expected) and len({e.tobytes() for e in expected}) == 3
    received = [arrival.received for arrival in robot.arrivals]
    gaps = np.diff(received)
    # Never silent: a proposal every 20 ms, or the fail-safe's zeros at 20 Hz.
    assert gaps.max() < 0.5, (gaps.max(), robot.summary(expected))
    assert time.monotonic() - received[-1] < 0.5
    # The frame stack restarts on the backward jump: the new phase's edit at once, after at
    # most one edit of the previous phase still in flight. On the forward jump it keeps its
    # frames and fills: edits of a mixed stack (at most frame_stack of them) come first.
    def other_edits(phase: int) -> list[Arrival]:
        return [arrival for arrival in robot.arrivals if arrival.phase == phase
                and arrival.action.any() and not np.array_equal(arrival.action, expected[phase])]

    back, ahead = other_edits(1), other_edits(2)
    summary = robot.summary(expected)
    assert len(back) <= 1 and all(np.array_equal(a.action, expected[0]) for a in back), summary
    assert 1 <= len(ahead) <= policy.editor_layout.frame_stack, summary
