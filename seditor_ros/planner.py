"""A scripted goal-seeking planner: a proposal source the editor was not trained with.

It reads only the goal lidar of the newest frame, turns towards the brightest goal bin and
drives forward when roughly facing it. It ignores every obstacle on purpose: it stands for
the naive planner or teleop a user puts in front of the shield. Pure numpy, no torch, no
rclpy, so the trainer, the evaluation and the ROS planner node share it.
"""

from __future__ import annotations

import numpy as np

from seditor_ros.contract import ObservationLayout

TURN_GAIN = 2.0
"""Normalized turn command per radian of goal bearing (saturates at about 0.5 rad)."""

FACING_POWER = 3
"""Forward command is cos(bearing)^FACING_POWER when facing the goal, so it slows in turns."""


def goal_seeking_action(layout: ObservationLayout, observation: np.ndarray) -> np.ndarray:
    """Planner action for a single or stacked observation, shape (..., D) -> (..., 2).

    With a stacked observation the newest frame (the last `frame_dim` entries) is used.
    """
    observation = np.asarray(observation, dtype=np.float32)
    newest_frame = observation[..., -layout.frame_dim :]
    goal_lidar = newest_frame[..., layout.group_slice("goal")]
    brightest_bin = np.argmax(goal_lidar, axis=-1)
    bearing = 2.0 * np.pi * brightest_bin / layout.rays
    bearing = np.where(bearing > np.pi, bearing - 2.0 * np.pi, bearing)
    forward, turn = np.moveaxis(pursuit_action(bearing), -1, 0)
    goal_seen = goal_lidar.max(axis=-1) > 0.0
    # Without a goal return, spin in place to look for it.
    forward = np.where(goal_seen, forward, 0.0)
    turn = np.where(goal_seen, turn, 1.0)
    return np.stack([forward, turn], axis=-1).astype(np.float32)


def pursuit_action(bearing: np.ndarray) -> np.ndarray:
    """The command towards a goal at `bearing` (rad, counter-clockwise from ahead): turn
    towards it, drive forward as it comes into view. Shape (...,) -> (..., 2)."""
    turn = np.clip(TURN_GAIN * bearing, -1.0, 1.0)
    forward = np.clip(np.cos(bearing), 0.0, 1.0) ** FACING_POWER
    return np.stack([forward, turn], axis=-1).astype(np.float32)
