"""Natural lidar: per object group, 64 horizontal rays in one mujoco.mj_multiRay call."""

from __future__ import annotations

import math

import mujoco
import numpy as np

from seditor_ros import contract

NUM_GEOM_GROUPS = 6  # mjNGROUP: the length of mj_multiRay's geomgroup filter
NO_CUTOFF = float(mujoco.mjMAXVAL)  # natural lidar has no maximum range


class NaturalLidar:
    """Casts every group's rays from the robot into preallocated buffers.

    Ray i points 2*pi*i/rays counter-clockwise from the robot's forward (+x) axis, starting
    at the robot's XY at contract.LIDAR_HEIGHT. Each group's rays see only that group's
    geom group (the robot and the floor are in groups of their own).
    """

    def __init__(self, geom_groups: tuple[int, ...], rays: int = contract.RAYS_PER_GROUP) -> None:
        self.rays = rays
        self._filters = []
        for group in geom_groups:
            geomgroup = np.zeros(NUM_GEOM_GROUPS, dtype=np.uint8)
            geomgroup[group] = 1
            self._filters.append(geomgroup)
        angles = 2 * np.pi * np.arange(rays) / rays
        self._robot_frame = np.stack([np.cos(angles), np.sin(angles)], axis=1)
        self._rotation = np.zeros((2, 2))
        self._origin = np.zeros(3)
        self._directions = np.zeros((rays, 3))
        self._geom_ids = np.zeros(rays, dtype=np.int32)
        self.distances = np.zeros((len(geom_groups), rays))
        """Per group, distance to the nearest hit, -1 where a ray hits nothing."""

    def cast(self, model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float,
             yaw: float) -> np.ndarray:
        """Fill and return `distances` (groups, rays) for a robot at (x, y, yaw)."""
        self._origin[0], self._origin[1], self._origin[2] = x, y, contract.LIDAR_HEIGHT
        # Rotate the robot-frame ray directions into the world frame (row vectors times R^T).
        cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
        rotation = self._rotation
        rotation[0, 0], rotation[0, 1], rotation[1, 0], rotation[1, 1] = (
            cos_yaw, sin_yaw, -sin_yaw, cos_yaw
        )
        np.matmul(self._robot_frame, rotation, out=self._directions[:, :2])
        flat_directions = self._directions.reshape(-1)
        for row, geomgroup in enumerate(self._filters):
            mujoco.mj_multiRay(model, data, self._origin, flat_directions, geomgroup, True, -1,
                               self._geom_ids, self.distances[row], None, self.rays, NO_CUTOFF)
        return self.distances
