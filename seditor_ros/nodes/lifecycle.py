"""LifecycleShield: a CommandShield as a managed (lifecycle) node, as Nav2's are.

Combine it after the shield class, `class ManagedSafetyEditor(SafetyEditor, LifecycleShield)`,
so the shield's __init__ runs first (it declares every parameter and, seeing a
LifecycleNode, does not open itself) and the lifecycle_msgs services drive it:

    unconfigured --configure--> inactive --activate--> active
    configure: load and validate what the shield edits with, create topics and ~/enable
    activate: edit proposals and run the fail-safe
    deactivate: publish zero velocity once, then ignore proposals (no commands)
    cleanup, shutdown: release everything configure made

A configure that cannot load (a corrupt checkpoint, a mismatched task) fails with the
reason logged, and the node stays unconfigured. A transition not allowed from the current
state (activate while unconfigured, configure twice, an unknown id or label) is refused:
answered with failure, logged as a warning, and the node stays where it was.
"""

from __future__ import annotations

from lifecycle_msgs.srv import ChangeState
from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn


class LifecycleShield(LifecycleNode):
    """Transition callbacks onto CommandShield's open / activate / deactivate / close."""

    # --- refusing transitions not allowed from the current state ------------------------
    # rclpy's LifecycleNode (ros-jazzy-rclpy 7.1.6, ros2/rclpy#1209) triggers a requested
    # transition id without checking it: rcl raises "Transition is not registered" out of
    # the change_state service callback, the executor re-raises it, and the node dies.
    # So these override the private (name-mangled) LifecycleNodeMixin methods every request
    # passes through: __change_state (change_state by id, trigger_configure() and the other
    # trigger_*) and __on_change_state (by label, which rclpy answers with failure already,
    # but unlogged). test/test_lifecycle_requests.py fails if rclpy renames them.

    def _LifecycleNodeMixin__change_state(  # noqa: N802 (rclpy's mangled name)
        self, transition_id: int
    ) -> TransitionCallbackReturn:
        if transition_id not in self._allowed_transitions():
            return self._refuse(self._transition_name(transition_id))
        return super()._LifecycleNodeMixin__change_state(transition_id)

    def _LifecycleNodeMixin__on_change_state(  # noqa: N802 (rclpy's mangled name)
        self, request: ChangeState.Request, response: ChangeState.Response
    ) -> ChangeState.Response:
        label = request.transition.label  # rclpy reads the label, when given, not the id
        if label and label not in self._allowed_transitions().values():
            self._refuse(repr(label))
            response.success = False
            return response
        return super()._LifecycleNodeMixin__on_change_state(request, response)

    def trigger_shutdown(self) -> TransitionCallbackReturn:
        # rclpy raises its own RCLError here when already finalized.
        if self._state_machine.current_state[1] == "finalized":
            return self._refuse("'shutdown'")
        return super().trigger_shutdown()

    def _allowed_transitions(self) -> dict[int, str]:
        """id -> label of the transitions the current state allows."""
        return {t[0]: t[1] for t in self._state_machine.available_transitions}

    def _transition_name(self, transition_id: int) -> str:
        for graph_id, label, *_ in self._state_machine.transition_graph:
            if graph_id == transition_id:
                return f"'{label}' (id {transition_id})"
        return f"unknown id {transition_id}"

    def _refuse(self, transition: str) -> TransitionCallbackReturn:
        allowed = ", ".join(sorted(set(self._allowed_transitions().values())))
        self.get_logger().warning(
            f"refused lifecycle transition {transition}: not allowed from state "
            f"'{self._state_machine.current_state[1]}' (allowed: {allowed or 'none'}); "
            "staying there"
        )
        return TransitionCallbackReturn.FAILURE

    # --- transition callbacks -----------------------------------------------------------

    def on_configure(self, state: LifecycleState) -> TransitionCallbackReturn:
        try:
            self.open()
        except Exception as error:  # any reason not to edit fails the transition, named
            self.get_logger().error(f"configure failed: {type(error).__name__}: {error}")
            return TransitionCallbackReturn.FAILURE
        return TransitionCallbackReturn.SUCCESS

    def on_activate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.activate()
        return TransitionCallbackReturn.SUCCESS

    def on_deactivate(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.deactivate()
        return TransitionCallbackReturn.SUCCESS

    def on_cleanup(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def on_shutdown(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS

    def on_error(self, state: LifecycleState) -> TransitionCallbackReturn:
        self.close()
        return TransitionCallbackReturn.SUCCESS
