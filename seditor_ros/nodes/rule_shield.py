"""rule_shield: the rule-based shield (Nav2 collision_monitor style) as a node.

The same CommandShield as safety_editor — topics, fail-safes, ~/enable, /diagnostics — with
seditor_ros.rule_shield instead of a checkpoint, on the same inputs a drop-in editor reads
(the lidar of the cost groups, no goal). Swap one for the other with `ros2 run` and a params
file (config/params/: the shield's settings are shared, the rule's own are described in
seditor_ros.rule_shield).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from seditor_ros import contract
from seditor_ros.nodes import common
from seditor_ros.nodes.command_shield import CommandShield
from seditor_ros.nodes.lifecycle import LifecycleShield
from seditor_ros.rule_shield import (
    ROBOT_ZONES,
    SHARED_FIELDS,
    FootprintRuleParameters,
    FootprintZones,
    RuleShieldParameters,
    RuleZones,
    default_parameters,
    shield_actions,
)


class RuleShield(CommandShield):
    SUMMARY = ("rule_shield: the rule-based shield (Nav2 collision_monitor style: stop and "
               "slowdown circles and the approach model) on the same inputs, topics and "
               "fail-safes as safety_editor.")

    def __init__(self, **node_kwargs) -> None:
        super().__init__("rule_shield", **node_kwargs)

    @classmethod
    def shield_parameters(cls, layout: contract.TaskLayout) -> (
        list[common.ParameterSpec]
    ):
        """The shared settings, then every robot's zones as `<robot>.<field>` (as a params
        file nests them), so one file configures either robot; the node uses its own. On a
        robot profile: its zones' margins beyond its footprint, under its name."""
        shared = default_parameters(layout.robot)
        specs = [common.ParameterSpec(f.name, getattr(shared, f.name), f.metadata["description"])
                 for f in SHARED_FIELDS]
        if isinstance(layout, contract.ProfileFrameLayout):
            return specs + [common.ParameterSpec(f"{layout.robot}.{f.name}",
                                                 getattr(shared, f.name),
                                                 f"{layout.robot}: {f.metadata['description']}")
                            for f in dataclasses.fields(FootprintZones)]
        for robot, zones in ROBOT_ZONES.items():
            specs += [common.ParameterSpec(f"{robot}.{f.name}", getattr(zones, f.name),
                                           f"{robot}: {f.metadata['description']}")
                      for f in dataclasses.fields(RuleZones)]
        return specs

    def declare_shield(self) -> None:
        robot = self.layout.robot
        values = {spec.name: common.declare(self, spec)
                  for spec in self.shield_parameters(self.layout)}
        own = {name.partition(".")[2]: value for name, value in values.items()
               if name.startswith(f"{robot}.")}
        shared = {f.name: values[f.name] for f in SHARED_FIELDS}
        record = (FootprintRuleParameters if isinstance(self.layout, contract.ProfileFrameLayout)
                  else RuleShieldParameters)
        self.parameters = record(robot=robot, **shared, **own)

    def load_shield(self) -> contract.TaskLayout:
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
    raise SystemExit(RuleShield.main(args))


def main_managed(args: list[str] | None = None) -> None:
    raise SystemExit(ManagedRuleShield.main(args))


if __name__ == "__main__":
    main()
