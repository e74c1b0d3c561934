"""The action mapping, for either family of task: a normalized action in [-1, 1]² means
(forward, turn) at the robot's top speeds, a Safety Gym robot's (ROBOTS) or a robot
profile's (its layout's v_max, omega_max)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from seditor_ros.contract.safety_gym import ROBOTS

if TYPE_CHECKING:
    from seditor_ros.contract.tasks import TaskLayout


def robot_speeds(robot: str | TaskLayout) -> tuple[float, float]:
    """(m/s, rad/s) that an action of +1 commands: a Safety Gym robot by name ("point",
    "car"), or the robot of a task layout (either family)."""
    if isinstance(robot, str):
        spec = ROBOTS[robot]
        return spec.v_max, spec.omega_max
    return robot.v_max, robot.omega_max


def action_to_velocity(robot: str | TaskLayout, action: np.ndarray) -> tuple[float, float]:
    """Normalized action in [-1, 1]^2 -> (forward m/s, turn rad/s); clips first."""
    v_max, omega_max = robot_speeds(robot)
    forward, turn = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return float(forward) * v_max, float(turn) * omega_max


def velocity_to_action(robot: str | TaskLayout, forward: float, turn: float) -> np.ndarray:
    """(forward m/s, turn rad/s) -> normalized action, clipped to [-1, 1]; NaN is an error."""
    if not (math.isfinite(forward) and math.isfinite(turn)):
        raise ValueError(f"non-finite velocity command ({forward}, {turn})")
    v_max, omega_max = robot_speeds(robot)
    # Clip in float64: a huge finite command is the limit, not a float32 overflow.
    action = np.clip([forward / v_max, turn / omega_max], -1.0, 1.0)
    return action.astype(np.float32)
