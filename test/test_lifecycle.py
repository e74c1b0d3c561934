"""managed_safety_editor over real DDS, driven through the lifecycle_msgs services as a
lifecycle manager drives it: every transition, what reaches cmd_vel in each state, and a
configure that fails on a corrupt checkpoint."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from geometry_msgs.msg import Twist, Vector3
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from test_nodes_support import SensorSource, random_readings

from seditor_ros import contract
from seditor_ros.nodes.rule_shield import ManagedRuleShield
from seditor_ros.nodes.safety_editor import ManagedSafetyEditor

LAYOUT = contract.layout_for_task("PointGoal1")


class Manager:
    """What a lifecycle manager does: call a node's change_state and get_state."""

    def __init__(self, ros, node_name: str) -> None:
        self.ros = ros
        helper = ros.helper_node("lifecycle_manager")
        self.change = helper.create_client(ChangeState, f"/{node_name}/change_state")
        self.get = helper.create_client(GetState, f"/{node_name}/get_state")
        assert ros.spin_until(self.change.service_is_ready, 10.0)

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.ros.spin_until(future.done, 10.0), "no answer from the lifecycle service"
        return future.result()

    def transition(self, transition_id: int) -> bool:
        return self._call(
            self.change, ChangeState.Request(transition=Transition(id=transition_id))
        ).success

    def state(self) -> int:
        return self._call(self.get, GetState.Request()).current_state.id


class Stack:
    """The rest of a robot's stack: sensors and a Twist proposal every 20 ms, and what
    arrives on cmd_vel."""

    def __init__(self, ros, proposal: Twist) -> None:
        self.ros = ros
        self.helper = ros.helper_node()
        self.source = SensorSource(self.helper, LAYOUT)
        self.proposals = self.helper.create_publisher(Twist, "cmd_vel_proposal", 10)
        self.proposal = proposal
        self.commands: list[Twist] = []
        self.helper.create_subscription(Twist, "cmd_vel", self.commands.append, 10)
        self.readings = random_readings(LAYOUT, np.random.default_rng(0))

    def drive(self, seconds: float) -> None:
        for _ in range(int(seconds / 0.02)):
            self.source.publish(self.readings)
            self.proposals.publish(self.proposal)
            self.ros.spin_for(0.02)


def test_every_transition_over_dds(ros, checkpoint: Path) -> None:
    editor = ros.add(ManagedSafetyEditor(**ros.kwargs(
        checkpoint=str(checkpoint), sensor_sync="latest", failsafe_rate=50.0,
    )))
    manager = Manager(ros, "safety_editor")
    stack = Stack(ros, Twist(linear=Vector3(x=0.3), angular=Vector3(z=0.2)))
    helper, commands, drive = stack.helper, stack.commands, stack.drive

    # Unconfigured: nothing loaded, no topics, nothing published.
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert helper.count_publishers("/cmd_vel") == 0
    assert not hasattr(editor, "policy")

    # Configure: the checkpoint is loaded and the topics exist, but nothing is commanded.
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    assert editor.policy.editor_inputs == "cost_groups"
    assert helper.count_publishers("/cmd_vel") == 1
    drive(0.5)
    assert commands == []

    # Activate: proposals are edited into commands.
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_ACTIVE
    drive(0.6)
    moving = [c for c in commands if (c.linear.x, c.angular.z) != (0.0, 0.0)]
    assert len(moving) >= 5, f"{len(commands)} commands, {len(moving)} non-zero"

    # Deactivate: one zero command, then silence although proposals keep coming.
    assert manager.transition(Transition.TRANSITION_DEACTIVATE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    ros.spin_until(lambda: (commands[-1].linear.x, commands[-1].angular.z) == (0.0, 0.0), 2.0)
    assert (commands[-1].linear.x, commands[-1].angular.z) == (0.0, 0.0)
    count = len(commands)
    drive(0.5)
    assert len(commands) == count

    # Reactivate from inactive: editing resumes.
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    drive(0.5)
    assert any((c.linear.x, c.angular.z) != (0.0, 0.0) for c in commands[count:])
    assert manager.transition(Transition.TRANSITION_DEACTIVATE)

    # Cleanup: the policy and every topic are released.
    assert manager.transition(Transition.TRANSITION_CLEANUP)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert not hasattr(editor, "policy")
    assert ros.spin_until(lambda: helper.count_publishers("/cmd_vel") == 0, 5.0)
    assert helper.count_subscribers("/cmd_vel_proposal") == 0

    # Configure again (a manager's restart), then shut down.
    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_INACTIVE
    assert manager.transition(Transition.TRANSITION_INACTIVE_SHUTDOWN)
    assert manager.state() == State.PRIMARY_STATE_FINALIZED
    assert helper.count_publishers("/cmd_vel") == 0


def test_configure_refuses_a_corrupt_checkpoint_and_stays_unconfigured(
    ros, tmp_path: Path, checkpoint: Path
) -> None:
    corrupt = tmp_path / "corrupt.safetensors"
    corrupt.write_bytes(checkpoint.read_bytes()[:1000])
    ros.add(ManagedSafetyEditor(**ros.kwargs(checkpoint=str(corrupt))))
    manager = Manager(ros, "safety_editor")
    assert not manager.transition(Transition.TRANSITION_CONFIGURE)
    assert manager.state() == State.PRIMARY_STATE_UNCONFIGURED
    assert helper_sees_no_command_topic(ros)


def helper_sees_no_command_topic(ros) -> bool:
    helper = ros.helper_node("observer")
    ros.spin_for(0.3)
    return helper.count_publishers("/cmd_vel") == 0


def test_the_managed_rule_shield_commands_only_while_active(ros) -> None:
    ros.add(ManagedRuleShield(**ros.kwargs(sensor_sync="latest")))
    manager = Manager(ros, "rule_shield")
    stack = Stack(ros, Twist(linear=Vector3(x=0.3)))
    commands, drive = stack.commands, stack.drive
    for group in LAYOUT.groups:  # nothing in sight: the proposal passes
        stack.readings.ranges[group][:] = np.inf

    assert manager.transition(Transition.TRANSITION_CONFIGURE)
    drive(0.3)
    assert commands == []
    assert manager.transition(Transition.TRANSITION_ACTIVATE)
    drive(0.5)
    assert any(c.linear.x > 0.2 for c in commands)
    assert manager.transition(Transition.TRANSITION_DEACTIVATE)
    assert ros.spin_until(lambda: commands[-1].linear.x == 0.0, 2.0)
