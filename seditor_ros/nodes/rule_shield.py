"""rule_shield: the rule-based shield (Nav2 collision_monitor style) as a node.

The same CommandShield as safety_editor — topics, fail-safes, ~/enable, /diagnostics — with
seditor_ros.rule_shield instead of a checkpoint, on the same inputs a drop-in editor reads
(the lidar of the cost groups, no goal). Swap one for the other with `ros2 run` and a params
file: config/rule_shield.yaml holds this node's parameters and their defaults.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from seditor_ros import contract
from seditor_ros.nodes import common
from seditor_ros.nodes.command_shield import CommandShield
from seditor_ros.nodes.lifecycle import LifecycleShield
from seditor_ros.rule_shield import (
    ROBOT_SECTION_FIELDS,
    RuleShieldParameters,
    load_parameters,
    shield_actions,
)


class RuleShield(CommandShield):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("rule_shield", **node_kwargs)

    def declare_shield(self) -> None:
        robot = self.layout.robot
        values = {}
        # Every robot's section, as the params file nests them (<robot>.footprint_radius),
        # so the one file configures either robot; this node uses its own.
        for section in contract.ROBOTS:
            defaults = load_parameters(section)
            for field in dataclasses.fields(RuleShieldParameters):
                per_robot = field.name in ROBOT_SECTION_FIELDS
                if field.name == "robot" or (section != robot and not per_robot):
                    continue
                name = f"{section}.{field.name}" if per_robot else field.name
                value = common.declare(
                    self, name, getattr(defaults, field.name), "see config/rule_shield.yaml"
                )
                if section == robot:
                    values[field.name] = value
        self.parameters = RuleShieldParameters(robot=robot, **values)

    def load_shield(self) -> contract.ObservationLayout:
        values = dataclasses.asdict(self.parameters)
        del values["robot"]
        self.shield_layout = contract.editor_layout(self.layout, "cost_groups")
        self.get_logger().info(
            f"shielding {self.get_parameter('task').value} commands with the rule shield "
            f"({', '.join(f'{k}={v}' for k, v in values.items())})"
        )
        return self.shield_layout

    def edit(self, observation: np.ndarray, proposal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        action = shield_actions(
            self.shield_layout, observation[None], proposal[None], self.parameters
        )[0]
        return action, action - proposal


class ManagedRuleShield(RuleShield, LifecycleShield):
    """rule_shield as a lifecycle node."""


def main(args: list[str] | None = None) -> None:
    raise SystemExit(common.run_node(RuleShield, args))


def main_managed(args: list[str] | None = None) -> None:
    raise SystemExit(common.run_node(ManagedRuleShield, args))


if __name__ == "__main__":
    main()
