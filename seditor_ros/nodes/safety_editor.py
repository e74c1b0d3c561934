"""safety_editor: the learned shield. sensors + cmd_vel_proposal -> SE policy -> cmd_vel.

The CommandShield (inputs, fail-safe, diagnostics, ~/enable) around a checkpoint's safety
editor: a = clip(â + 2Δa) with the deterministic Δa, on the observation the checkpoint's
editor was trained on (a drop-in editor reads no goal lidar); with `backstop: true` the
geometric backstop then checks that command on the same observation (the hybrid shield).
`managed_safety_editor` is the same node as a lifecycle (managed) node.
"""

from __future__ import annotations

import numpy as np

from seditor_ros import contract
from seditor_ros.nodes import common
from seditor_ros.nodes.command_shield import CommandShield
from seditor_ros.nodes.lifecycle import LifecycleShield
from seditor_ros.policy.checkpoint import CheckpointError
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.rule_shield.backstop import (
    BACKSTOP_FIELDS,
    Backstop,
    BackstopParameters,
    resolved_parameters,
)

CHECKPOINT = common.ParameterSpec(
    "checkpoint", "",
    "UM+SE checkpoint (.safetensors); empty: the shipped models/<task>.safetensors (with "
    "robot_profile: models/<profile>.safetensors)",
)


BACKSTOP = common.ParameterSpec(
    "backstop", False,
    "Run the geometric backstop (seditor_ros.rule_shield.backstop, settings backstop.*) "
    "after the learned edit, in the same callback: it changes only motion that closes on an "
    "obstacle within backstop.time_before_collision and never blocks a turn in place; "
    "/diagnostics counts which layer acted",
)


def backstop_parameters(layout: contract.TaskLayout) -> list[common.ParameterSpec]:
    """`backstop.<field>` for every backstop setting, defaults from config/backstop.yaml for
    the layout's robot."""
    defaults = resolved_parameters(layout)
    return [common.ParameterSpec(f"backstop.{f.name}", float(getattr(defaults, f.name)),
                                 f"Backstop: {f.metadata['description']}", minimum=0.0)
            for f in BACKSTOP_FIELDS]


class SafetyEditor(CommandShield):
    SUMMARY = ("safety_editor: the learned shield (SEditor). Edits cmd_vel_proposal into "
               "cmd_vel with a checkpoint's safety editor; zero velocity on missing, stale or "
               "invalid input.")

    def __init__(self, **node_kwargs) -> None:
        super().__init__("safety_editor", **node_kwargs)

    @classmethod
    def shield_parameters(cls, layout: contract.TaskLayout) -> (
        list[common.ParameterSpec]
    ):
        return [CHECKPOINT, BACKSTOP, *backstop_parameters(layout)]

    def load_shield(self) -> contract.TaskLayout:
        model = common.model_name(self.layout, self.get_parameter("task").value)
        path = common.checkpoint_path(self.get_parameter("checkpoint").value, model)
        # Refuses a missing, corrupt or mismatched checkpoint, naming the mismatch.
        self.policy = ShieldPolicy.load(path, layout=self.layout, require_editor=True)
        editor_layout = self.policy.editor_layout
        if isinstance(editor_layout, contract.ProfileFrameLayout):
            sees = f"{editor_layout.sectors} scan sectors and the odometry twist"
        else:
            sees = f"{', '.join(editor_layout.groups)} lidar"
        self.backstop = None
        self.acted = {"editor": 0, "backstop": 0}
        if self.get_parameter("backstop").value:
            values = {f.name: self.get_parameter(f"backstop.{f.name}").value
                      for f in BACKSTOP_FIELDS}
            # Raises on an invalid setting, naming it (the node is refused).
            self.backstop = Backstop.for_task(self.get_parameter("task").value, editor_layout,
                                              BackstopParameters(**values))
        self.get_logger().info(f"editing {model} commands with {path} (editor sees "
                               f"{self.policy.editor_inputs}: {sees})"
                               + (", then the backstop" if self.backstop else ""))
        return editor_layout

    def release_shield(self) -> None:
        del self.policy

    def edit(self, observation: np.ndarray, proposal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        edited, delta = self.policy.edit(observation, proposal)
        self.acted["editor"] += bool(np.any(edited != proposal))
        if self.backstop is None:
            return edited, delta
        action = self.backstop(observation[None], edited[None])[0]
        self.acted["backstop"] += bool(np.any(action != edited))
        return action, delta

    def shield_values(self) -> list[tuple[str, str]]:
        return [("backstop", "on" if self.backstop else "off"),
                *((f"{layer}_acted", str(count)) for layer, count in self.acted.items())]


class ManagedSafetyEditor(SafetyEditor, LifecycleShield):
    """safety_editor as a lifecycle node: configure loads and validates the checkpoint."""


def main(args: list[str] | None = None) -> None:
    raise SystemExit(SafetyEditor.main(args, refusals=(CheckpointError,)))


def main_managed(args: list[str] | None = None) -> None:
    raise SystemExit(ManagedSafetyEditor.main(args, refusals=(CheckpointError,)))


if __name__ == "__main__":
    main()
