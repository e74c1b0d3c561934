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
reason logged, and the node stays unconfigured.
"""

from __future__ import annotations

from rclpy.lifecycle import LifecycleNode, LifecycleState, TransitionCallbackReturn


class LifecycleShield(LifecycleNode):
    """Transition callbacks onto CommandShield's open / activate / deactivate / close."""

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
