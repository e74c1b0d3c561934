"""The rule-based shield in the style of Nav2's collision_monitor (numpy, no torch, no
rclpy): its settings (parameters) and the shield itself (sources, zones, actions)."""

from seditor_ros.rule_shield.parameters import (
    NODE_NAME,
    ROBOT_SECTION_FIELDS,
    ROBOT_ZONES,
    SHARED_FIELDS,
    RuleShieldParameters,
    RuleZones,
    default_parameters,
    load_parameters,
)
from seditor_ros.rule_shield.shield import (
    NO_LIMIT,
    Approach,
    LidarSource,
    ObstaclePoints,
    Slowdown,
    Stop,
    Twist,
    Zone,
    obstacle_points,
    shield_actions,
    zones,
)

__all__ = [
    "NODE_NAME", "NO_LIMIT", "ROBOT_SECTION_FIELDS", "ROBOT_ZONES", "SHARED_FIELDS", "Approach",
    "LidarSource", "ObstaclePoints", "RuleShieldParameters", "RuleZones", "Slowdown", "Stop",
    "Twist", "Zone", "default_parameters", "load_parameters", "obstacle_points",
    "shield_actions", "zones",
]
