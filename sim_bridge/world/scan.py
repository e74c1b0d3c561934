"""A robot profile's 2D lidar: one LaserScan of every obstacle, in metres, as its driver
publishes it (REP 117 and the profile's noise, dropout and near-range reading).

The true ranges come from one mujoco.mj_multiRay call from the lidar's mounting pose; the
driver's readings (`driver_ranges`) add what a real scanner does to them, seeded by the
env's generator, so training sees what the node sees.
"""

from __future__ import annotations

import math

import mujoco
import numpy as np

from seditor_ros.profiles import Lidar

NUM_GEOM_GROUPS = 6  # mjNGROUP: the length of mj_multiRay's geomgroup filter
SCAN_HEIGHT = 0.15
"""m above the floor where the rays run (below every obstacle's top, above the floor)."""


class ProfileLidar:
    """Casts a profile lidar's rays into a preallocated buffer.

    Ray i points angle_min + i * angle_increment counter-clockwise from the lidar's +x,
    which sits at the profile's mount (x, y, yaw) in the robot's frame. The rays see only
    `geom_group` (the obstacles), never the robot.
    """

    def __init__(self, lidar: Lidar, geom_group: int) -> None:
        self.lidar = lidar
        self._geomgroup = np.zeros(NUM_GEOM_GROUPS, dtype=np.uint8)
        self._geomgroup[geom_group] = 1
        angles = lidar.angle_min + lidar.angle_increment * np.arange(lidar.rays)
        self._base_link_angles = angles + lidar.mount.yaw
        self._origin = np.zeros(3)
        self._directions = np.zeros((lidar.rays, 3))
        self._geom_ids = np.zeros(lidar.rays, dtype=np.int32)
        self.distances = np.zeros(lidar.rays)
        """True distance (m) to the nearest obstacle along each ray; +inf where none."""

    def cast(self, model: mujoco.MjModel, data: mujoco.MjData, x: float, y: float,
             yaw: float) -> np.ndarray:
        """Fill and return `distances` for a robot whose base_link is at (x, y, yaw)."""
        mount = self.lidar.mount
        cos_yaw, sin_yaw = math.cos(yaw), math.sin(yaw)
        self._origin[0] = x + cos_yaw * mount.x - sin_yaw * mount.y
        self._origin[1] = y + sin_yaw * mount.x + cos_yaw * mount.y
        self._origin[2] = SCAN_HEIGHT
        world_angles = self._base_link_angles + yaw
        self._directions[:, 0] = np.cos(world_angles)
        self._directions[:, 1] = np.sin(world_angles)
        mujoco.mj_multiRay(model, data, self._origin, self._directions.reshape(-1),
                           self._geomgroup, True, -1, self._geom_ids, self.distances, None,
                           self.lidar.rays, float(mujoco.mjMAXVAL))
        self.distances[self._geom_ids < 0] = np.inf
        return self.distances


def driver_ranges(true_ranges: np.ndarray, lidar: Lidar, rng: np.random.Generator) -> np.ndarray:
    """What the lidar's driver publishes for these true ranges (float32, metres).

    A return gets Gaussian noise of σ(r) (profiles.Lidar.noise_sigma_at); a ray drops out
    (+inf) with probability `dropout`; a reading beyond range_max is no return (+inf, REP
    117); one below range_min is what the driver publishes there (`too_close`: -inf, or 0.0
    as LDS-01 drivers do, which readers take as no return).
    """
    true_ranges = np.asarray(true_ranges, dtype=np.float64)
    hit = np.isfinite(true_ranges)
    noisy = np.where(hit, true_ranges, 0.0)
    noisy = noisy + rng.standard_normal(noisy.shape) * lidar.noise_sigma_at(noisy)
    readings = np.where(hit, noisy, np.inf)
    readings[readings > lidar.range_max] = np.inf
    readings[hit & (readings < lidar.range_min)] = -np.inf if lidar.too_close == "-inf" else 0.0
    readings[rng.random(readings.shape) < lidar.dropout] = np.inf
    return readings.astype(np.float32)
