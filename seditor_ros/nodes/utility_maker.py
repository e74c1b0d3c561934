"""utility_maker: the UM half of a checkpoint proposes a velocity for every sensor set.

One possible source of `cmd_vel_proposal` (teleop or a planner can publish there instead).
A TwistStamped proposal carries the stamp of the sensor set it was computed from, so the
safety editor edits it with that same set even when DDS delivers topics out of order.
"""

from __future__ import annotations

from geometry_msgs.msg import Twist, TwistStamped
from rclpy.node import Node

from seditor_ros.nodes import common, conversions
from seditor_ros.nodes.sensor_inputs import SensorInputs, SensorSet
from seditor_ros.policy.inference import ShieldPolicy


class UtilityMaker(Node):
    def __init__(self, **node_kwargs) -> None:
        super().__init__("utility_maker", **node_kwargs)
        self.layout = common.declare_task(self)
        path = common.checkpoint_path(
            common.declare(
                self, "checkpoint", "",
                "Checkpoint whose UM (or single) policy proposes; empty: models/<task>.safetensors",
            ),
            self.get_parameter("task").value,
        )
        self.stamped = common.declare(
            self, "stamped", False,
            "Publish TwistStamped proposals stamped with their sensor set (for sync_proposals)",
        )
        self.frame_id = common.declare(
            self, "frame_id", "base_link", "header.frame_id of TwistStamped proposals"
        )
        self.policy = ShieldPolicy.load(path, layout=self.layout)
        self.get_logger().info(f"proposing with {path}")
        self.sensors = SensorInputs(self, self.layout, self.on_sensor_set, self.on_invalid_sensors)
        self.publisher = self.create_publisher(
            TwistStamped if self.stamped else Twist, "cmd_vel_proposal", 10
        )

    def on_sensor_set(self, sensor_set: SensorSet) -> None:
        # A duplicate (re-sent) set is answered again: the first answer may have been lost.
        twist = conversions.twist_from_action(
            self.layout.robot, self.policy.propose(sensor_set.observation)
        )
        if not self.stamped:
            self.publisher.publish(twist)
            return
        message = TwistStamped(twist=twist)
        message.header.stamp = conversions.ns_to_stamp(sensor_set.stamp_ns)
        message.header.frame_id = self.frame_id
        self.publisher.publish(message)

    def on_invalid_sensors(self, problem: str) -> None:
        # No proposal: the safety editor sees the same input and fails safe.
        self.get_logger().warn(
            f"no proposal, invalid sensor input: {problem}", throttle_duration_sec=5.0
        )


def main(args: list[str] | None = None) -> None:
    raise SystemExit(common.run_node(UtilityMaker, args))


if __name__ == "__main__":
    main()
