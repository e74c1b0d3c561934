"""The one observation/action contract shared by the gym envs, the trainer and the ROS nodes.

Everything that decides what a policy sees or what its action means lives here, once, for
both families of task: the Safety Gym tasks (safety_gym: the POINT and CAR robots, per-class
natural lidar) and the robot-profile worlds (profile: one scan in metres reduced to sectors,
odometry); how a LaserScan is read (scan); the frame stack (frames); what an action means
(actions); and the one door both families go through (tasks). No torch, no rclpy: the
worlds, the trainer and the nodes all import this package, which is why the editor's ROS
observation equals the training one bit for bit. Import it whole (`from seditor_ros import
contract`); the modules are its chapters.
"""

from seditor_ros.contract.actions import action_to_velocity, robot_speeds, velocity_to_action
from seditor_ros.contract.frames import EDITOR_INPUTS, FRAME_STACK, FrameStack
from seditor_ros.contract.profile import (
    CLUTTER_LEVELS,
    GOAL_RANGE_SCALE,
    PROFILE_LAYOUT_VERSION,
    ClutterTaskId,
    ProfileFrameLayout,
    ProfileReadings,
    parse_clutter_task,
    profile_frame,
    profile_layout,
    sectors_from_scan,
)
from seditor_ros.contract.safety_gym import (
    CONTACT_COST_GROUPS,
    COST_GROUPS,
    LAYOUT_VERSION,
    LIDAR_HEIGHT,
    PENETRABLE_GROUPS,
    RAYS_PER_GROUP,
    ROBOTS,
    TASK_GROUPS,
    TASK_NAMES,
    ObservationLayout,
    RobotSpec,
    SensorReadings,
    TaskId,
    cost_groups,
    distances_from_lidar,
    frame_from_readings,
    lidar_from_ranges,
    parse_task,
    quaternion_to_matrix,
    ranges_from_distances,
)
from seditor_ros.contract.scan import (
    MAX_INVALID_RAY_SHARE,
    SCAN_SECTORS,
    ranges_from_scan,
    scan_sectors,
    sector_rays,
)
from seditor_ros.contract.tasks import (
    TaskLayout,
    body_velocity,
    editor_layout,
    layout_for_task,
    parse_any_task,
    stacked_columns,
)

__all__ = [
    "CLUTTER_LEVELS", "CONTACT_COST_GROUPS", "COST_GROUPS", "EDITOR_INPUTS", "FRAME_STACK",
    "GOAL_RANGE_SCALE", "LAYOUT_VERSION", "LIDAR_HEIGHT", "MAX_INVALID_RAY_SHARE",
    "PENETRABLE_GROUPS", "PROFILE_LAYOUT_VERSION", "RAYS_PER_GROUP", "ROBOTS", "SCAN_SECTORS",
    "TASK_GROUPS", "TASK_NAMES", "ClutterTaskId", "FrameStack", "ObservationLayout",
    "ProfileFrameLayout", "ProfileReadings", "RobotSpec", "SensorReadings", "TaskId", "TaskLayout",
    "action_to_velocity", "body_velocity", "cost_groups", "distances_from_lidar", "editor_layout",
    "frame_from_readings", "layout_for_task", "lidar_from_ranges", "parse_any_task",
    "parse_clutter_task", "parse_task", "profile_frame", "profile_layout", "quaternion_to_matrix",
    "ranges_from_distances", "ranges_from_scan", "robot_speeds", "scan_sectors", "sector_rays",
    "sectors_from_scan", "stacked_columns", "velocity_to_action",
]
