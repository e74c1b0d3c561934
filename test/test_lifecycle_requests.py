"""Lifecycle requests a node's current state does not allow (issue item 5, ros2/rclpy#1209):
over real DDS, as Nav2's lifecycle_manager sends them, each is answered with failure and
logged, the node stays in its state and keeps running, and allowed transitions still work."""

from __future__ import annotations

import numpy as np
import pytest
from geometry_msgs.msg import Twist, Vector3
from lifecycle_msgs.msg import State, Transition
from lifecycle_msgs.srv import ChangeState, GetState
from rclpy.lifecycle import TransitionCallbackReturn
from test_nodes_support import RosHarness, SensorSource, random_readings

from seditor_ros import contract
from seditor_ros.nodes.rule_shield import ManagedRuleShield
from seditor_ros.nodes.safety_editor import ManagedSafetyEditor

LAYOUT = contract.layout_for_task("PointGoal1")
UNKNOWN_ID = 99


class LifecycleClient:
    """A separate node calling `/<node>/change_state` and `/<node>/get_state`."""

    def __init__(self, ros: RosHarness, node_name: str) -> None:
        self.ros = ros
        client_node = ros.helper_node("lifecycle_client")
        self.change = client_node.create_client(ChangeState, f"/{node_name}/change_state")
        self.get = client_node.create_client(GetState, f"/{node_name}/get_state")
        assert ros.spin_until(lambda: self.change.service_is_ready()
                              and self.get.service_is_ready(), 10.0)

    def _call(self, client, request):
        future = client.call_async(request)
        assert self.ros.spin_until(future.done, 10.0), "no answer from the lifecycle service"
        return future.result()

    def transition(self, transition_id: int = 0, label: str = "") -> bool:
        request = ChangeState.Request(transition=Transition(id=transition_id, label=label))
        return self._call(self.change, request).success

    def state(self) -> int:
        return self._call(self.get, GetState.Request()).current_state.id

    def refused(self, state: int, transition_id: int = 0, label: str = "") -> bool:
        """The request is answered with failure and leaves the node in `state`."""
        return not self.transition(transition_id, label) and self.state() == state


def test_refused_requests_leave_the_safety_editor_running_in_its_state(
    ros: RosHarness, capfd: pytest.CaptureFixture[str]
) -> None:
    editor = ros.add(ManagedSafetyEditor(**ros.kwargs(  # the shipped PointGoal1 checkpoint
        sensor_sync="latest", failsafe_rate=50.0,
    )))
    client = LifecycleClient(ros, "safety_editor")
    unconfigured, inactive, active = (
        State.PRIMARY_STATE_UNCONFIGURED, State.PRIMARY_STATE_INACTIVE, State.PRIMARY_STATE_ACTIVE
    )

    assert client.state() == unconfigured
    assert client.refused(unconfigured, Transition.TRANSITION_ACTIVATE)
    assert client.refused(unconfigured, Transition.TRANSITION_DEACTIVATE)
    assert client.refused(unconfigured, UNKNOWN_ID)
    assert client.refused(unconfigured, label="activate")
    assert client.refused(unconfigured, label="not_a_transition")

    assert client.transition(Transition.TRANSITION_CONFIGURE)
    assert client.state() == inactive
    assert client.refused(inactive, Transition.TRANSITION_CONFIGURE)
    assert client.refused(inactive, Transition.TRANSITION_DEACTIVATE)

    assert client.transition(Transition.TRANSITION_ACTIVATE)
    assert client.state() == active
    assert client.refused(active, Transition.TRANSITION_CONFIGURE)
    assert client.refused(active, Transition.TRANSITION_ACTIVATE)
    assert client.refused(active, Transition.TRANSITION_CLEANUP)
    assert client.refused(active, label="configure")

    # Still editing: proposals in, commands out on cmd_vel.
    sender = ros.helper_node("stack")
    source = SensorSource(sender, LAYOUT)
    proposals = sender.create_publisher(Twist, "cmd_vel_proposal", 10)
    commands: list[Twist] = []
    sender.create_subscription(Twist, "cmd_vel", commands.append, 10)
    readings = random_readings(LAYOUT, np.random.default_rng(0))
    for _ in range(25):
        source.publish(readings)
        proposals.publish(Twist(linear=Vector3(x=0.3)))
        ros.spin_for(0.02)
    assert len(commands) >= 5, f"{len(commands)} commands while active"

    # The direct Python path refuses the same way instead of raising.
    assert editor.trigger_configure() == TransitionCallbackReturn.FAILURE
    assert client.state() == active
    assert client.transition(label="deactivate")
    assert client.state() == inactive

    log = capfd.readouterr().err
    assert "refused lifecycle transition 'activate' (id 3): not allowed from state " \
        "'unconfigured' (allowed: configure, shutdown)" in log
    assert f"refused lifecycle transition unknown id {UNKNOWN_ID}" in log
    assert "refused lifecycle transition 'not_a_transition'" in log
    assert "refused lifecycle transition 'configure' (id 1): not allowed from state " \
        "'active'" in log


def test_refused_requests_leave_the_rule_shield_running_and_shut_down_twice(
    ros: RosHarness,
) -> None:
    shield = ros.add(ManagedRuleShield(**ros.kwargs(sensor_sync="latest")))
    client = LifecycleClient(ros, "rule_shield")

    assert client.refused(State.PRIMARY_STATE_UNCONFIGURED, Transition.TRANSITION_ACTIVATE)
    assert client.transition(Transition.TRANSITION_CONFIGURE)
    assert client.refused(State.PRIMARY_STATE_INACTIVE, Transition.TRANSITION_CONFIGURE)
    assert client.transition(Transition.TRANSITION_ACTIVATE)
    assert client.state() == State.PRIMARY_STATE_ACTIVE

    assert client.transition(label="shutdown")
    assert client.state() == State.PRIMARY_STATE_FINALIZED
    assert client.refused(State.PRIMARY_STATE_FINALIZED, Transition.TRANSITION_CONFIGURE)
    assert client.refused(State.PRIMARY_STATE_FINALIZED, label="shutdown")
    assert shield.trigger_shutdown() == TransitionCallbackReturn.FAILURE
