"""Hard limits applied after any shield: speed and acceleration caps on the command.

What a velocity_smoother or safety_limiter does behind Nav2's collision_monitor, in the
node that already owns the command: the edited (or passed-through) action is clipped to
the speed limits, then its change since the last command to the acceleration limits. No
rclpy: the nodes hold one CommandLimits and change its fields from parameter callbacks.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from seditor_ros import contract

LIMIT_DESCRIPTIONS = {
    "max_linear_speed": "m/s cap on forward speed after the edit (default: the trained "
                        "robot's; set it to your robot's)",
    "max_reverse_speed": "m/s cap on reverse speed after the edit (default: the trained "
                         "robot's; 0 for a robot that cannot see behind it)",
    "max_angular_speed": "rad/s cap on |turn| after the edit (default: the trained robot's; "
                         "set it to your robot's)",
    "max_linear_accel": "m/s² cap on the change of forward; 0: off",
    "max_angular_accel": "rad/s² cap on the change of turn; 0: off",
}
"""The limits' parameters (m/s, rad/s, m/s², rad/s²), the only ones that change at run time."""
LIMIT_PARAMETERS = tuple(LIMIT_DESCRIPTIONS)
SPEED_LIMITS = ("max_linear_speed", "max_reverse_speed", "max_angular_speed")


@dataclass
class CommandLimits:
    robot: str | contract.TaskLayout
    """The trained robot: a Safety Gym robot's name or a task layout (contract.robot_speeds)."""
    max_linear_speed: float
    """m/s forward (default: the trained robot's v_max, which the action range enforces)."""
    max_reverse_speed: float
    """m/s backward (default: the trained robot's v_max)."""
    max_angular_speed: float
    """rad/s (default: the trained robot's ω_max)."""
    max_linear_accel: float = 0.0
    """m/s²; 0: off (the editor was trained on a robot that tracks steps in ~0.1 s)."""
    max_angular_accel: float = 0.0
    """rad/s²; 0: off."""
    _last: tuple[np.ndarray, float] | None = field(default=None, repr=False)

    @classmethod
    def trained_robot(cls, robot: str | contract.TaskLayout) -> CommandLimits:
        v_max, omega_max = contract.robot_speeds(robot)
        return cls(robot, v_max, v_max, omega_max)

    @staticmethod
    def check(name: str, value: float) -> str | None:
        """Why `value` cannot be limit `name`, or None."""
        if not (isinstance(value, float) and math.isfinite(value) and value >= 0.0):
            return f"{name} must be a finite float >= 0, got {value!r}"
        return None

    def above_the_robot(self, name: str, value: float) -> str | None:
        """A warning if speed limit `name` = `value` exceeds what the trained robot's action
        range can command (the limit then never acts), or None."""
        if name not in SPEED_LIMITS:
            return None
        v_max, omega_max = contract.robot_speeds(self.robot)
        most = omega_max if name == "max_angular_speed" else v_max
        if value <= most:
            return None
        robot = self.robot if isinstance(self.robot, str) else self.robot.robot
        return (f"{name} {value:g} is above the trained {robot} robot's {most:g}: the "
                "editor never commands more, so this limit cannot act; set it to your "
                "robot's limit")

    def apply(self, action: np.ndarray, now: float) -> tuple[np.ndarray, list[str]]:
        """The limited normalized action (float32) and the names of the limits that clipped."""
        scale = np.array(contract.robot_speeds(self.robot))
        velocity = np.asarray(action, dtype=np.float64) * scale
        clipped = []
        lowest = np.array([-self.max_reverse_speed, -self.max_angular_speed])
        highest = np.array([self.max_linear_speed, self.max_angular_speed])
        limited = np.clip(velocity, lowest, highest)
        forward_limit = "max_linear_speed" if velocity[0] > 0 else "max_reverse_speed"
        clipped += [name for name, hit in zip((forward_limit, "max_angular_speed"),
                                              limited != velocity, strict=True) if hit]
        if self._last is not None:
            previous, then = self._last
            accels = np.array([self.max_linear_accel, self.max_angular_accel])
            step = np.where(accels > 0, accels * max(now - then, 0.0), np.inf)
            change = np.clip(limited - previous, -step, step)
            clipped += [name for name, hit in zip(("max_linear_accel", "max_angular_accel"),
                                                  change != limited - previous, strict=True)
                        if hit]
            limited = previous + change
        self._last = (limited, now)
        if not clipped:  # bit for bit: an unclipped command is the action itself
            return np.asarray(action, dtype=np.float32), clipped
        return (limited / scale).astype(np.float32), clipped

    def stopped(self, now: float) -> None:
        """A fail-safe zero went out (immediately, not ramped): ramp up from rest."""
        self._last = (np.zeros(2), now)
