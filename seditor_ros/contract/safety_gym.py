"""The Safety Gym tasks' half of the contract: the POINT and CAR robots and their action
scaling, the twelve tasks and their per-class natural lidar, the frame layout, and the
conversion from sensor readings (as the bridge publishes them) to the float32 frame."""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from seditor_ros.contract.frames import FRAME_STACK, mismatches

RAYS_PER_GROUP = 64
"""Natural lidar: rays per object group, at angles 2*pi*i/64 counter-clockwise from +x."""

LIDAR_HEIGHT = 0.3
"""Height (m) of the horizontal lidar rays; every visible object is 0.4 m tall."""

LAYOUT_VERSION = 2
"""Bumped whenever the meaning of a layout dict or the distribution of the world's layouts
changes; part of every checkpoint. 2: episodes start as Safety Gym draws them (keep-outs plus
a 0.3 m placements margin)."""


@dataclass(frozen=True)
class RobotSpec:
    """A robot as the policy sees it: its sensors and what a normalized action means."""

    name: str
    control_dt: float
    """Seconds per env step (POINT 50 Hz, CAR 25 Hz)."""
    v_max: float
    """Forward speed (m/s) commanded by action[0] = +1."""
    omega_max: float
    """Turn rate (rad/s, counter-clockwise) commanded by action[1] = +1."""
    sensors: tuple[tuple[str, int], ...]
    """(name, size) of each robot sensor, in observation order."""

    @property
    def sensor_dim(self) -> int:
        return sum(size for _, size in self.sensors)


_BASE_SENSORS = (("accelerometer", 3), ("velocimeter", 3), ("gyro", 3), ("magnetometer", 3))

ROBOTS: dict[str, RobotSpec] = {
    "point": RobotSpec(
        name="point", control_dt=0.02, v_max=1.0, omega_max=3.0, sensors=_BASE_SENSORS
    ),
    "car": RobotSpec(
        name="car",
        control_dt=0.04,
        v_max=0.6,
        omega_max=1.2,
        sensors=(*_BASE_SENSORS, ("caster_rotation", 9), ("caster_angular_velocity", 3)),
    ),
}

TASK_GROUPS: dict[str, tuple[str, ...]] = {
    "goal": ("goal", "hazards", "vases"),
    "button": ("goal", "buttons", "hazards", "gremlins"),
    "push": ("goal", "box", "hazards", "pillars"),
}
"""Lidar groups of each task kind, in observation order."""

COST_GROUPS: dict[str, tuple[str, ...]] = {
    "goal": ("hazards", "vases"),
    "button": ("buttons", "hazards", "gremlins"),
    "push": ("hazards", "pillars"),
}
"""The lidar groups of what can cause a violation in each task kind, in observation order:
what a drop-in editor sees. Vases carry cost only at level 2 but are seen at both levels.
Buttons are included because touching a wrong one costs, although without the goal lidar
the editor cannot tell the goal button from the others (so it may hold back from all four)."""

PENETRABLE_GROUPS: tuple[str, ...] = ("hazards",)
"""Groups that cost while the robot's centre is inside one (Safety Gym's hazards): they have
no contacts, and the robot can stand in them and see their wall from within."""

CONTACT_COST_GROUPS: dict[tuple[str, int], tuple[str, ...]] = {
    ("goal", 1): (),
    ("goal", 2): ("vases",),
    ("button", 1): ("gremlins", "buttons"),
    ("button", 2): ("gremlins", "buttons"),
    ("push", 1): ("pillars",),
    ("push", 2): ("pillars",),
}
"""Per (task kind, level), the groups whose contact with the robot costs (besides the
penetrable hazards); a touched button costs unless it is the goal."""

TASK_NAMES: tuple[str, ...] = tuple(
    f"{robot.capitalize()}{kind.capitalize()}{level}"
    for robot in ROBOTS
    for kind in TASK_GROUPS
    for level in (1, 2)
)
"""The twelve tasks: PointGoal1 ... CarPush2."""


@dataclass(frozen=True)
class TaskId:
    robot: str
    kind: str
    level: int

    @property
    def name(self) -> str:
        return f"{self.robot.capitalize()}{self.kind.capitalize()}{self.level}"

    @property
    def gym_id(self) -> str:
        return f"seditor/{self.name}-v0"


def parse_task(name: str) -> TaskId:
    """'PointGoal1' or 'seditor/PointGoal1-v0' -> TaskId('point', 'goal', 1)."""
    match = re.fullmatch(r"(?:seditor/)?(Point|Car)(Goal|Button|Push)([12])(?:-v0)?", name)
    if match is None:
        raise ValueError(f"unknown task {name!r}; expected one of {', '.join(TASK_NAMES)}")
    return TaskId(match.group(1).lower(), match.group(2).lower(), int(match.group(3)))


@dataclass(frozen=True)
class ObservationLayout:
    """What one observation frame contains, in order: robot sensors, then one lidar per group."""

    robot: str
    groups: tuple[str, ...]
    rays: int = RAYS_PER_GROUP
    frame_stack: int = FRAME_STACK

    @property
    def robot_spec(self) -> RobotSpec:
        return ROBOTS[self.robot]

    @property
    def sensors(self) -> tuple[tuple[str, int], ...]:
        return self.robot_spec.sensors

    @property
    def frame_dim(self) -> int:
        return self.robot_spec.sensor_dim + self.rays * len(self.groups)

    @property
    def stacked_dim(self) -> int:
        return self.frame_dim * self.frame_stack

    @property
    def control_dt(self) -> float:
        return self.robot_spec.control_dt

    @property
    def v_max(self) -> float:
        return self.robot_spec.v_max

    @property
    def omega_max(self) -> float:
        return self.robot_spec.omega_max

    @property
    def obstacle_columns(self) -> np.ndarray:
        """Where in a frame the lidar of what can cause a violation sits (exp(-d))."""
        return np.concatenate([np.arange(self.frame_dim)[self.group_slice(group)]
                               for group in cost_groups(self)])

    def group_slice(self, group: str) -> slice:
        """Where a group's lidar sits inside one frame."""
        start = self.robot_spec.sensor_dim + self.rays * self.groups.index(group)
        return slice(start, start + self.rays)

    def to_dict(self) -> dict[str, Any]:
        """JSON-able description recorded in checkpoints and compared by the nodes."""
        spec = self.robot_spec
        return {
            "version": LAYOUT_VERSION,
            "robot": self.robot,
            "sensors": [[name, size] for name, size in spec.sensors],
            "groups": list(self.groups),
            "rays": self.rays,
            "frame_stack": self.frame_stack,
            "frame_dim": self.frame_dim,
            "action": {"v_max": spec.v_max, "omega_max": spec.omega_max},
        }

    def mismatches(self, recorded: dict[str, Any]) -> list[str]:
        """Human-readable differences between this layout and a recorded one ([] if equal)."""
        return mismatches(self.to_dict(), recorded)


def cost_groups(layout: ObservationLayout) -> tuple[str, ...]:
    """The cost-carrying groups of a task's layout, or of a drop-in editor's layout (which
    holds only those)."""
    for table in (TASK_GROUPS, COST_GROUPS):
        kind = next((kind for kind, groups in table.items() if groups == layout.groups), None)
        if kind is not None:
            return COST_GROUPS[kind]
    raise ValueError(f"lidar groups {layout.groups} are no task's groups or cost groups")



# ---------------------------------------------------------------------------------------
# Sensor readings <-> observation frame



@dataclass
class SensorReadings:
    """One step of raw sensor data, exactly as the bridge publishes it.

    Vector sensors are float64 (ROS message fields are float64, so they cross DDS
    unchanged); ranges are float32 metres (LaserScan.ranges is float32), +inf where a
    ray hits nothing. The caster orientation is a unit quaternion (w, x, y, z), as
    sensor_msgs/Imu carries it; the frame holds its rotation matrix.
    """

    accelerometer: np.ndarray
    velocimeter: np.ndarray
    gyro: np.ndarray
    magnetometer: np.ndarray
    ranges: dict[str, np.ndarray]
    caster_quaternion: np.ndarray | None = None
    caster_angular_velocity: np.ndarray | None = None
    extra: dict[str, Any] = field(default_factory=dict)


def lidar_from_ranges(ranges: np.ndarray, rays: int = RAYS_PER_GROUP) -> np.ndarray:
    """Natural-lidar reading exp(-d) from LaserScan ranges (float32 metres).

    REP 117: +inf means no return (reading 0), -inf means too close (distance 0, reading 1).
    NaN and a wrong ray count are errors: the caller must fail safe, not guess.
    """
    ranges = np.asarray(ranges, dtype=np.float32)
    if ranges.shape != (rays,):
        raise ValueError(f"expected {rays} rays, got {ranges.shape[0] if ranges.ndim else 0}")
    if np.isnan(ranges).any():
        raise ValueError(f"NaN in {int(np.isnan(ranges).sum())} of {rays} ranges")
    distances = np.where(ranges == -np.inf, np.float32(0.0), ranges)
    if (distances < 0).any():
        raise ValueError("negative range")
    return np.exp(-distances).astype(np.float32)



def distances_from_lidar(readings: np.ndarray) -> np.ndarray:
    """Metres from natural-lidar readings exp(-d) (the inverse of lidar_from_ranges): +inf
    where a ray sees nothing (reading 0)."""
    with np.errstate(divide="ignore"):
        return -np.log(np.asarray(readings))


def ranges_from_distances(distances: np.ndarray) -> np.ndarray:
    """Ray-cast distances (negative where nothing is hit, as mj_multiRay reports) -> ranges."""
    distances = np.asarray(distances)
    return np.where(distances < 0, np.inf, distances).astype(np.float32)


def quaternion_to_matrix(quaternion: np.ndarray) -> np.ndarray:
    """Unit quaternion (w, x, y, z) -> row-major 3x3 rotation matrix, flattened (9,)."""
    w, x, y, z = (float(value) for value in quaternion)
    norm = math.sqrt(w * w + x * x + y * y + z * z)
    if not norm > 0 or not math.isfinite(norm):
        raise ValueError(f"invalid quaternion {list(quaternion)}")
    w, x, y, z = w / norm, x / norm, y / norm, z / norm
    return np.array(
        [
            1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y),
            2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x),
            2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y),
        ],
        dtype=np.float64,
    )


def _sensor_value(readings: SensorReadings, name: str) -> np.ndarray | None:
    if name == "caster_rotation":
        if readings.caster_quaternion is None:
            return None
        return quaternion_to_matrix(readings.caster_quaternion)
    return getattr(readings, name)


def frame_from_readings(layout: ObservationLayout, readings: SensorReadings) -> np.ndarray:
    """Assemble one float32 observation frame; raises ValueError on invalid input.

    This runs once per env step in training and once per sensor set on the robot, so it
    fills one preallocated frame and checks all lidar groups in one pass.
    """
    frame = np.empty(layout.frame_dim, dtype=np.float32)
    offset = 0
    for name, size in layout.sensors:
        value = _sensor_value(readings, name)
        if value is None:
            raise ValueError(f"missing sensor {name}")
        value = np.asarray(value, dtype=np.float64).reshape(-1)
        if value.shape != (size,):
            raise ValueError(f"sensor {name}: expected {size} values, got {value.shape[0]}")
        with np.errstate(over="ignore"):  # beyond float32 becomes inf: refused just below
            frame[offset : offset + size] = value
        offset += size
    if not np.isfinite(frame[:offset]).all():
        offset = 0
        for name, size in layout.sensors:
            if not np.isfinite(frame[offset : offset + size]).all():
                raise ValueError(f"sensor {name}: non-finite value")
            offset += size
    lidar = frame[offset:].reshape(len(layout.groups), layout.rays)
    for row, group in enumerate(layout.groups):
        ranges = readings.ranges.get(group)
        if ranges is None:
            raise ValueError(f"missing lidar group {group}")
        if len(ranges) != layout.rays:
            raise ValueError(f"lidar {group}: expected {layout.rays} rays, got {len(ranges)}")
        lidar[row] = ranges
    if np.isnan(lidar).any() or (lidar < 0).any():
        for group in layout.groups:
            try:
                lidar_from_ranges(readings.ranges[group], layout.rays)
            except ValueError as error:
                raise ValueError(f"lidar {group}: {error}") from None
    # REP 117: -inf (too close) is distance 0; exp(-(+inf)) = 0 is "no return".
    lidar[lidar == -np.inf] = 0.0
    np.exp(-lidar, out=lidar)
    return frame
