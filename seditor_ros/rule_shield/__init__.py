"""The rule-based shield in the style of Nav2's collision_monitor (numpy, no torch, no
rclpy): its settings (parameters) and the shield itself (sources, zones, actions)."""

from seditor_ros.rule_shield.parameters import (
    NODE_NAME,
    PROFILE_SECTION_FIELDS,
    ROBOT_SECTION_FIELDS,
    ROBOT_ZONES,
    SHARED_FIELDS,
    FootprintRuleParameters,
    FootprintZones,
    ModelSettings,
    RuleParameters,
    RuleShieldParameters,
    RuleZones,
    default_parameters,
    load_parameters,
    rule_parameters_from_dict,
)
from seditor_ros.rule_shield.shield import (
    NO_LIMIT,
    Approach,
    LidarSource,
    ObstaclePoints,
    ScanSource,
    Slowdown,
    Stop,
    Twist,
    Zone,
    grown_polygon,
    obstacle_points,
    shield_actions,
    zones,
)

__all__ = [
    "NODE_NAME", "NO_LIMIT", "PROFILE_SECTION_FIELDS", "ROBOT_SECTION_FIELDS", "ROBOT_ZONES",
    "SHARED_FIELDS", "Approach", "FootprintRuleParameters", "FootprintZones", "LidarSource",
    "ModelSettings", "ObstaclePoints", "RuleParameters", "RuleShieldParameters", "RuleZones",
    "ScanSource", "Slowdown", "Stop", "Twist", "Zone", "default_parameters", "grown_polygon",
    "load_parameters", "obstacle_points", "rule_parameters_from_dict", "shield_actions",
    "zones",
]
