"""safety_editor: the learned shield. sensors + cmd_vel_proposal -> SE policy -> cmd_vel.

The CommandShield (inputs, fail-safe, diagnostics, ~/enable) around a checkpoint's safety
editor: a = clip(â + 2Δa) with the deterministic Δa, on the observation the checkpoint's
editor was trained on (a drop-in editor reads no goal lidar). `managed_safety_editor` is
the same node as a lifecycle (managed) node.
"""

from __future__ import annotations

import numpy as np

from seditor_ros import contract
from seditor_ros.nodes import common
from seditor_ros.nodes.command_shield import CommandShield
from seditor_ros.nodes.lifecycle import LifecycleShield
from seditor_ros.policy.checkpoint import CheckpointError
from seditor_ros.policy.inference import ShieldPolicy

CHECKPOINT = common.ParameterSpec(
    "checkpoint", "",
    "UM+SE checkpoint (.safetensors); empty: the shipped models/<task>.safetensors (with "
    "robot_profile: models/<profile>.safetensors)",
)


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
        return [CHECKPOINT]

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
        self.get_logger().info(f"editing {model} commands with {path} (editor sees "
                               f"{self.policy.editor_inputs}: {sees})")
        return editor_layout

    def release_shield(self) -> None:
        del self.policy

    def edit(self, observation: np.ndarray, proposal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self.policy.edit(observation, proposal)


class ManagedSafetyEditor(SafetyEditor, LifecycleShield):
    """safety_editor as a lifecycle node: configure loads and validates the checkpoint."""


def main(args: list[str] | None = None) -> None:
    raise SystemExit(SafetyEditor.main(args, refusals=(CheckpointError,)))


def main_managed(args: list[str] | None = None) -> None:
    raise SystemExit(ManagedSafetyEditor.main(args, refusals=(CheckpointError,)))


if __name__ == "__main__":
    main()
