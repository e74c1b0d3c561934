"""The robot-profile worlds' half of the contract (config/robots): one scan in metres,
odometry, and for the UM and critics the goal."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass
from typing import Any

import numpy as np

from seditor_ros.contract.frames import FRAME_STACK, mismatches
from seditor_ros.contract.scan import SCAN_SECTORS, ranges_from_scan, scan_sectors, sector_rays
from seditor_ros.profiles import RobotProfile, load_profile

CLUTTER_LEVELS = (1, 2)
"""Clutter1 (sparse) and Clutter2 (dense): sim_bridge.world.clutter.LEVELS."""
GOAL_RANGE_SCALE = 10.0
"""m: a profile frame's goal distance is min(distance, this) / this."""


@dataclass(frozen=True)
class ClutterTaskId:
    """A cluttered world driven by a robot profile: 'Clutter1-turtlebot3_burger'."""

    level: int
    profile: str

    @property
    def name(self) -> str:
        return f"Clutter{self.level}-{self.profile}"

    @property
    def gym_id(self) -> str:
        return f"seditor/{self.name}-v0"


def parse_clutter_task(name: str) -> ClutterTaskId:
    """'Clutter1-jackal' or 'seditor/Clutter1-jackal-v0' -> ClutterTaskId(1, 'jackal')."""
    levels = "".join(str(level) for level in CLUTTER_LEVELS)
    match = re.fullmatch(rf"(?:seditor/)?Clutter([{levels}])-([a-z][a-z0-9_]*?)(?:-v0)?", name)
    if match is None:
        raise ValueError(f"unknown profile task {name!r}; expected Clutter<level>-<profile> "
                         f"with a level in {CLUTTER_LEVELS}")
    return ClutterTaskId(int(match.group(1)), match.group(2))


PROFILE_LAYOUT_VERSION = 1
"""Bumped whenever the meaning of a profile layout dict or the distribution of the profile
worlds (sim_bridge.world.clutter: layouts, physics, costs) changes; part of every profile
checkpoint and calibration file."""


@dataclass(frozen=True)
class ProfileFrameLayout:
    """One frame of a profile world, in order: the scan's sectors (exp(-d), 0 where a sector
    sees nothing), the odometry twist (forward / max_linear_speed, turn / max_angular_speed)
    and, for the UM and critics only, the goal (min(distance, GOAL_RANGE_SCALE) /
    GOAL_RANGE_SCALE, cos bearing, sin bearing). No IMU, no magnetometer: what every Nav2
    robot publishes (`scan`, `odom`). A normalized action means the profile's speeds, as
    the odometry twist does."""

    profile: RobotProfile
    goal: bool
    sectors: int = SCAN_SECTORS
    frame_stack: int = FRAME_STACK

    @property
    def robot(self) -> str:
        return self.profile.name

    @property
    def frame_dim(self) -> int:
        return self.sectors + 2 + (3 if self.goal else 0)

    @property
    def stacked_dim(self) -> int:
        return self.frame_dim * self.frame_stack

    @property
    def control_dt(self) -> float:
        return self.profile.control_dt

    @property
    def v_max(self) -> float:
        return self.profile.max_linear_speed

    @property
    def omega_max(self) -> float:
        return self.profile.max_angular_speed

    @property
    def obstacle_columns(self) -> np.ndarray:
        """Where in a frame the scan's sectors sit (exp(-d)): every return is an obstacle."""
        return np.arange(self.sectors)

    @property
    def lidar_origin(self) -> np.ndarray:
        """(2,) where the lidar sits in base_link (m)."""
        mount = self.profile.lidar.mount
        return np.array([mount.x, mount.y])

    @property
    def sector_directions(self) -> np.ndarray:
        """(sectors, 3, 2) unit vectors in base_link along each sector's first, middle and
        last ray: where its nearest return may lie (the min-pooled sector hides which)."""
        lidar = self.profile.lidar
        first, last = sector_rays(lidar.rays, self.sectors)
        rays = np.stack([first, (first + last) / 2.0, last], axis=1)
        angles = lidar.angle_min + lidar.angle_increment * rays + lidar.mount.yaw
        return np.stack([np.cos(angles), np.sin(angles)], axis=-1)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description recorded in checkpoints and compared by the nodes: what the
        frame holds, the robot it means (footprint, speeds, control rate) and the scan
        geometry its sectors are pooled from. Noise and dropout are the world's, not the
        contract's."""
        profile, lidar = self.profile, self.profile.lidar
        return {
            "version": PROFILE_LAYOUT_VERSION,
            "robot": profile.name,
            "sectors": self.sectors,
            "goal": self.goal,
            "frame_stack": self.frame_stack,
            "frame_dim": self.frame_dim,
            "footprint": profile.footprint.model_dump(mode="json", exclude_none=True),
            "scan": {"rays": lidar.rays, "angle_min": lidar.angle_min,
                     "angle_max": lidar.angle_max, "range_min": lidar.range_min,
                     "range_max": lidar.range_max,
                     "mount": lidar.mount.model_dump(mode="json")},
            "action": {"v_max": self.v_max, "omega_max": self.omega_max},
            "control_dt": self.control_dt,
        }

    def mismatches(self, recorded: dict[str, Any]) -> list[str]:
        """Human-readable differences between this layout and a recorded one ([] if equal)."""
        return mismatches(self.to_dict(), recorded)


def profile_layout(task: ClutterTaskId, goal: bool = True) -> ProfileFrameLayout:
    """The layout of a profile task (its shipped profile); with the goal: the UM's."""
    return ProfileFrameLayout(load_profile(task.profile), goal)


def profile_frame(layout: ProfileFrameLayout, sector_ranges: np.ndarray,
                  twist: tuple[float, float], max_speeds: tuple[float, float],
                  goal: tuple[float, float] | None = None) -> np.ndarray:
    """A profile frame (ProfileFrameLayout) from scan_sectors' metres, the odometry twist
    (m/s, rad/s), the profile's (max_linear_speed, max_angular_speed) and, when the layout
    has it, the goal as (distance m, bearing rad counter-clockwise from the robot's +x)."""
    sector_ranges = np.asarray(sector_ranges, dtype=np.float32)
    if sector_ranges.shape != (layout.sectors,):
        raise ValueError(f"expected {layout.sectors} sectors, got {sector_ranges.shape}")
    if (goal is None) == layout.goal:
        raise ValueError("a goal is given exactly when the layout has one")
    parts = [np.exp(-sector_ranges),
             np.array([twist[0] / max_speeds[0], twist[1] / max_speeds[1]], np.float32)]
    if goal is not None:
        distance, bearing = goal
        parts.append(np.array([min(distance, GOAL_RANGE_SCALE) / GOAL_RANGE_SCALE,
                               math.cos(bearing), math.sin(bearing)], np.float32))
    return np.concatenate(parts).astype(np.float32)


@dataclass(frozen=True)
class ProfileReadings:
    """One step of a profile robot's raw sensors, as the bridge publishes them: the scan as
    its driver sends it (float32 m; REP 117, or the driver's value inside range_min) and the
    odometry twist (forward m/s, turn rad/s, float64 as nav_msgs/Odometry carries it)."""

    scan: np.ndarray
    twist: tuple[float, float]


def sectors_from_scan(layout: ProfileFrameLayout, ranges: np.ndarray, range_min: float,
                      range_max: float) -> tuple[np.ndarray, int]:
    """A profile scan as its editor sees it, and its count of invalid rays: read as REP 117
    and collision_monitor read it (ranges_from_scan), min-pooled into the layout's sectors
    (scan_sectors). The world and the nodes both call this."""
    cleaned, invalid = ranges_from_scan(ranges, range_min, range_max)
    return scan_sectors(cleaned, layout.sectors), invalid
