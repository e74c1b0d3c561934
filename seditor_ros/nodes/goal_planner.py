"""goal_planner: the scripted goal-seeking planner as a ROS proposal source.

Drives at the goal and ignores every obstacle (seditor_ros.planner): the naive planner a
user puts in front of the shield. Same parameters, sensor handling and stamped lockstep
handshake as utility_maker (seditor_ros.nodes.proposals), so it replaces it as is.
"""

from __future__ import annotations

from functools import partial

from rclpy.node import Node

from seditor_ros.nodes import common
from seditor_ros.nodes.proposals import ProposalPublisher, proposal_parameters
from seditor_ros.planner import goal_seeking_action

SUMMARY = ("goal_planner: a scripted planner that drives at the goal and ignores obstacles, "
           "proposing on cmd_vel_proposal for every sensor set.")


class GoalPlanner(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("goal_planner", **node_kwargs)
        layout = common.declare_task(self, profiles=False)
        self.get_logger().info(f"proposing {self.get_parameter('task').value} goal-seeking")
        self.proposals = ProposalPublisher(self, layout, partial(goal_seeking_action, layout))


def main(args: list[str] | None = None) -> None:
    raise SystemExit(common.run_node(
        GoalPlanner, args, summary=SUMMARY,
        parameters=lambda: [common.TASK, *proposal_parameters(common.DEFAULT_LAYOUT)],
    ))


if __name__ == "__main__":
    main()
