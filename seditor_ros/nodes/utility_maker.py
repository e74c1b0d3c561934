"""utility_maker: the UM half of a checkpoint proposes a velocity for every sensor set.

One possible source of `cmd_vel_proposal` (teleop, goal_planner or any planner can publish
there instead); sensors in and proposals out are seditor_ros.nodes.proposals'.
"""

from __future__ import annotations

from rclpy.node import Node

from seditor_ros.nodes import common
from seditor_ros.nodes.proposals import ProposalPublisher, proposal_parameters
from seditor_ros.policy.checkpoint import CheckpointError
from seditor_ros.policy.inference import ShieldPolicy

CHECKPOINT = common.ParameterSpec(
    "checkpoint", "",
    "Checkpoint whose UM (or single) policy proposes; empty: models/<task>.safetensors",
)
SUMMARY = ("utility_maker: the UM half of a checkpoint proposes a velocity on "
           "cmd_vel_proposal for every sensor set.")


class UtilityMaker(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("utility_maker", **node_kwargs)
        layout = common.declare_task(self, profiles=False)
        path = common.checkpoint_path(
            common.declare(self, CHECKPOINT), self.get_parameter("task").value
        )
        self.policy = ShieldPolicy.load(path, layout=layout)
        self.get_logger().info(f"proposing with {path}")
        self.proposals = ProposalPublisher(self, layout, self.policy.propose)


def main(args: list[str] | None = None) -> None:
    raise SystemExit(common.run_node(
        UtilityMaker, args, refusals=(CheckpointError,), summary=SUMMARY,
        parameters=lambda: [common.TASK, CHECKPOINT, *proposal_parameters(common.DEFAULT_LAYOUT)],
    ))


if __name__ == "__main__":
    main()
