"""What every proposal node shares: sensor sets in, one `cmd_vel_proposal` per set out.

utility_maker and goal_planner differ only in the function that turns a stacked
observation into a normalized action, so either is a drop-in for the other. A
TwistStamped proposal carries the stamp of the sensor set it was computed from, so the
safety editor edits it with that same set even when DDS delivers topics out of order.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from rclpy.node import Node

from seditor_ros import contract
from seditor_ros.nodes import common, conversions
from seditor_ros.nodes.sensor_inputs import (
    SensorInputs,
    SensorSet,
    declare_sensor_settings,
    sensor_parameters,
)

STAMPED = common.ParameterSpec(
    "stamped", False,
    "Publish TwistStamped proposals stamped with their sensor set (for sync_proposals)",
)
FRAME_ID = common.ParameterSpec(
    "frame_id", "base_link", "header.frame_id of TwistStamped proposals"
)


def proposal_parameters(layout: contract.ObservationLayout) -> list[common.ParameterSpec]:
    """What every proposal node declares after `task` (ProposalPublisher declares them)."""
    return [STAMPED, FRAME_ID, *sensor_parameters(layout)]


class ProposalPublisher:
    """Subscribes `node` to the sensors and publishes `propose(observation)` for every set."""

    def __init__(
        self,
        node: Node,
        layout: contract.ObservationLayout,
        propose: Callable[[np.ndarray], np.ndarray],
    ) -> None:
        self.node = node
        self.layout = layout
        self.propose = propose
        stamped = common.declare(node, STAMPED)
        self.publisher = common.VelocityPublisher(
            node, "cmd_vel_proposal", layout.robot, stamped, common.declare(node, FRAME_ID), 10,
        )
        self.sensors = SensorInputs(
            node, layout, declare_sensor_settings(node, layout), self.on_sensor_set,
            self.on_invalid_sensors,
        )

    def on_sensor_set(self, sensor_set: SensorSet) -> None:
        # A duplicate (re-sent) set is answered again: the first answer may have been lost.
        self.publisher.publish(
            self.propose(sensor_set.observation), conversions.ns_to_stamp(sensor_set.stamp_ns)
        )

    def on_invalid_sensors(self, problem: str) -> None:
        # No proposal: the safety editor sees the same input and fails safe.
        self.node.get_logger().warn(
            f"no proposal, invalid sensor input: {problem}", throttle_duration_sec=5.0
        )
