"""An escape-aware geometric backstop (issue 32's first layer): it acts only on the part of
a command that closes on an obstacle within a short horizon of the footprint's approach
model, and never blocks rotating in place or moving away.

For each command the proposed twist is held and simulated from the robot's pose (Euler
steps of `simulation_time_step` for `time_before_collision`, as Nav2's approach model);
the forward speed is scaled down in steps of `speed_step` (the turn kept) until the
footprint's path closes on no obstacle point:
- a point outside the footprint at the start may not come inside it on the path;
- a point already inside (the robot touches it, or stands in a penetrable hazard it sees
  from within) may not come closer to the robot's centre: motion that leaves is let
  through, motion that goes deeper is not.
Scale 0 (rotation in place) always passes, so the backstop never freezes a robot that can
turn away. Sources and footprints are the rule shield's (Safety Gym: the cost groups' lidar
and a circle; a robot profile: the scan's sectors and its own circle or polygon).

Numpy only, like the rule shield; not yet wired into the nodes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from seditor_ros import contract
from seditor_ros.rule_shield.parameters import ROBOT_ZONES
from seditor_ros.rule_shield.shield import Stop, Zone, held_twist_poses, obstacle_points


@dataclass(frozen=True)
class BackstopParameters:
    """Names as in Nav2's collision_monitor where it has one."""

    time_before_collision: float = 1.0
    """s of constant-twist simulation (the horizon)."""
    simulation_time_step: float = 0.05
    """s between simulated poses."""
    speed_step: float = 0.1
    """Share of the proposed forward speed removed per try (1.0, 0.9, ... 0.0)."""

    def __post_init__(self) -> None:
        if not 0 < self.simulation_time_step <= self.time_before_collision:
            raise ValueError("need 0 < simulation_time_step <= time_before_collision")
        if not 0 < self.speed_step <= 1:
            raise ValueError("need 0 < speed_step <= 1")


def footprint_zone(layout: contract.TaskLayout) -> Zone:
    """The robot's footprint as a zone: a Safety Gym robot's circle (the rule shield's), or a
    robot profile's circle or polygon."""
    if isinstance(layout, contract.ProfileFrameLayout):
        footprint = layout.profile.footprint
        if footprint.radius is not None:
            return Zone(footprint.radius, 1, Stop())
        return Zone(0.0, 1, Stop(), np.array(footprint.polygon, dtype=np.float64))
    if layout.robot not in ROBOT_ZONES:
        raise ValueError(f"no footprint for robot {layout.robot!r}")
    return Zone(ROBOT_ZONES[layout.robot].footprint_radius, 1, Stop())


def backstop_actions(
    layout: contract.TaskLayout,
    observations: np.ndarray,
    commands: np.ndarray,
    parameters: BackstopParameters = BackstopParameters(),
) -> np.ndarray:
    """The commands (N, 2) normalized, their forward part scaled where it would close on an
    obstacle within the horizon (float32); the turn is never changed."""
    commands = np.clip(np.asarray(commands, dtype=np.float64).reshape(-1, 2), -1.0, 1.0)
    if not np.isfinite(commands).all():
        raise ValueError("non-finite command")
    obstacles = obstacle_points(layout, observations)
    zone = footprint_zone(layout)
    v_max, omega_max = contract.robot_speeds(layout)
    dt = parameters.simulation_time_step
    steps = math.floor(parameters.time_before_collision / dt + 1e-9)
    scales = np.append(np.arange(1.0, 1e-9, -parameters.speed_step), 0.0)  # 1.0 ... 0.0
    start = np.zeros((len(commands), 1, 3))
    inside_now = zone.contains(obstacles, start)[:, 0, :]  # (N, P)
    distance_now = np.hypot(obstacles.points[..., 0], obstacles.points[..., 1])  # (N, P)
    turn = commands[:, 1] * omega_max
    chosen = np.zeros(len(commands))
    undecided = np.ones(len(commands), dtype=bool)
    for scale in scales:
        poses = held_twist_poses(commands[:, 0] * v_max * scale, turn, dt, steps)
        inside = zone.contains(obstacles, poses)  # (N, K, P)
        closes = (inside & ~inside_now[:, None, :]).any(axis=(1, 2))
        centre_distance = np.hypot(obstacles.points[:, None, :, 0] - poses[..., 0, None],
                                   obstacles.points[:, None, :, 1] - poses[..., 1, None])
        deeper = (inside_now[:, None, :] & (centre_distance < distance_now[:, None, :] - 1e-9)
                  ).any(axis=(1, 2))
        fits = undecided & (~(closes | deeper) | (scale == 0.0))
        chosen[fits] = scale
        undecided &= ~fits
        if not undecided.any():
            break
    actions = np.stack([commands[:, 0] * chosen, commands[:, 1]], axis=-1)
    return actions.astype(np.float32)
