"""The one observation/action contract shared by the gym env, the trainer and the ROS nodes.

Everything that decides what a policy sees or what its action means lives here, once:
robots and their action scaling, tasks and their lidar groups, the frame layout, the
frame stack, and the conversions between sensor readings (as the bridge publishes them)
and the flat float32 observation. No torch, no rclpy: the world, the trainer and the nodes
all import this module, which is why the editor's ROS observation equals the training one
bit for bit.
"""

from __future__ import annotations

import math
import re
from dataclasses import dataclass, field
from typing import Any

import numpy as np

RAYS_PER_GROUP = 64
"""Natural lidar: rays per object group, at angles 2*pi*i/64 counter-clockwise from +x."""

FRAME_STACK = 4
"""Frames the agent stacks (oldest first); the first frame is repeated after a reset."""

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

EDITOR_INPUTS = ("cost_groups", "full")
"""What the safety editor sees besides the proposal: `cost_groups` (the drop-in filter: robot
sensors and COST_GROUPS lidar, no task input such as the goal) or `full` (the paper's editor:
the whole observation)."""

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
        expected = self.to_dict()
        return [
            f"{key}: checkpoint has {recorded.get(key)!r}, expected {value!r}"
            for key, value in expected.items()
            if recorded.get(key) != value
        ]


def layout_for_task(task: str | TaskId) -> ObservationLayout:
    task_id = parse_task(task) if isinstance(task, str) else task
    return ObservationLayout(robot=task_id.robot, groups=TASK_GROUPS[task_id.kind])


def cost_groups(layout: ObservationLayout) -> tuple[str, ...]:
    """The cost-carrying groups of a task's layout, or of a drop-in editor's layout (which
    holds only those)."""
    for table in (TASK_GROUPS, COST_GROUPS):
        kind = next((kind for kind, groups in table.items() if groups == layout.groups), None)
        if kind is not None:
            return COST_GROUPS[kind]
    raise ValueError(f"lidar groups {layout.groups} are no task's groups or cost groups")


def editor_layout(layout: ObservationLayout, editor_inputs: str) -> ObservationLayout:
    """The layout of what the safety editor sees (EDITOR_INPUTS) in a task of `layout`,
    besides the proposal."""
    if editor_inputs == "full":
        return layout
    if editor_inputs == "cost_groups":
        return ObservationLayout(layout.robot, cost_groups(layout), layout.rays,
                                 layout.frame_stack)
    raise ValueError(f"editor inputs must be one of {EDITOR_INPUTS}, got {editor_inputs!r}")


def stacked_columns(full: ObservationLayout, part: ObservationLayout) -> np.ndarray:
    """Indices into `full`'s stacked observation that give `part`'s stacked observation.

    `part` has the same robot and frame stack and a subset of the groups, so selecting these
    columns of a training observation equals assembling `part`'s frames from the same
    readings, bit for bit (what the editor node does).
    """
    if part.robot != full.robot or part.frame_stack != full.frame_stack:
        raise ValueError(f"{part} is not a part of {full}")
    sensor_dim = full.robot_spec.sensor_dim
    frame_columns = [np.arange(sensor_dim)]
    frame_columns += [np.arange(full.frame_dim)[full.group_slice(group)] for group in part.groups]
    in_frame = np.concatenate(frame_columns)
    return np.concatenate([in_frame + k * full.frame_dim for k in range(full.frame_stack)])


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


MAX_INVALID_RAY_SHARE = 0.5
"""Default share of a scan's rays that may be invalid (NaN, or finite outside [range_min,
range_max]: 0.0 included) before the whole scan is refused and the robot stops; fewer are
read as no return, so one bad ray never stops a robot (nodes: `max_invalid_ray_share`)."""


def ranges_from_scan(
    ranges: np.ndarray, range_min: float, range_max: float
) -> tuple[np.ndarray, int]:
    """A LaserScan's ranges read as REP 117 and Nav2's collision_monitor read them.

    Returns float32 ranges in which every ray is a distance in [range_min, range_max] or
    +inf (no return), and the number of invalid rays. Per ray: -inf (too close) is an
    obstacle at range_min; +inf is no return; NaN and finite values outside [range_min,
    range_max] (drivers send 0.0 for no return) are invalid and read as no return. The
    simulator publishes range_min 0 and range_max +inf, so its scans pass unchanged.
    """
    if not (math.isfinite(range_min) and range_min >= 0.0 and range_max >= range_min):
        raise ValueError(
            f"scan limits range_min {range_min:g} m, range_max {range_max:g} m: "
            "need 0 <= range_min <= range_max"
        )
    ranges = np.asarray(ranges, dtype=np.float32)
    too_close = ranges == -np.inf
    no_return = ranges == np.inf
    with np.errstate(invalid="ignore"):  # NaN compares false: invalid
        in_limits = (ranges >= np.float32(range_min)) & (ranges <= np.float32(range_max))
    invalid = ~(too_close | no_return | in_limits)
    cleaned = np.where(too_close, np.float32(range_min), ranges)
    cleaned[invalid] = np.inf
    return cleaned.astype(np.float32, copy=False), int(invalid.sum())


SCAN_SECTORS = 36
"""Sectors a robot profile's scan is reduced to for the editor (10° each for a 360° scan)."""


def scan_sectors(ranges: np.ndarray, sectors: int = SCAN_SECTORS) -> np.ndarray:
    """A scan read by ranges_from_scan (metres or +inf), min-pooled into `sectors` sectors.

    Sector k holds rays floor(k·n/sectors) up to floor((k+1)·n/sectors) − 1, in ray order
    (angle_min first), so every ray is in exactly one sector and sector sizes differ by at
    most one ray. Each sector is its nearest return (+inf where none): one close obstacle
    anywhere in a sector shows, whatever the scan's resolution. The profile worlds call this,
    and the nodes are to call the same function on their LaserScan.
    """
    ranges = np.asarray(ranges, dtype=np.float32)
    if ranges.ndim != 1 or len(ranges) < sectors:
        raise ValueError(f"a scan of {ranges.shape} ranges cannot fill {sectors} sectors")
    if np.isnan(ranges).any() or (ranges < 0).any():
        raise ValueError("scan_sectors takes ranges read by ranges_from_scan (no NaN, no −inf)")
    starts = (np.arange(sectors) * len(ranges)) // sectors
    return np.minimum.reduceat(ranges, starts)


def sector_rays(rays: int, sectors: int = SCAN_SECTORS) -> tuple[np.ndarray, np.ndarray]:
    """The first and the last ray index of each of scan_sectors' sectors."""
    starts = (np.arange(sectors + 1) * rays) // sectors
    return starts[:-1], starts[1:] - 1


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


class FrameStack:
    """The last `num_frames` frames, oldest first, concatenated; works on (D,) or (N, D).

    After `reset` the first frame fills every slot. For vector envs, `reset_rows`
    restarts chosen rows only (episodes that just ended).
    """

    def __init__(self, num_frames: int = FRAME_STACK) -> None:
        self.num_frames = num_frames
        self._frames: np.ndarray | None = None

    def reset(self, frame: np.ndarray) -> np.ndarray:
        frame = np.asarray(frame, dtype=np.float32)
        self._frames = np.repeat(frame[..., None, :], self.num_frames, axis=-2)
        return self.stacked()

    def push(self, frame: np.ndarray) -> np.ndarray:
        if self._frames is None:
            return self.reset(frame)
        self._frames = np.roll(self._frames, -1, axis=-2)
        self._frames[..., -1, :] = frame
        return self.stacked()

    def reset_rows(self, rows: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """Restart the stack of the rows where `rows` is True with their new first frames."""
        assert self._frames is not None and self._frames.ndim == 3
        self._frames[rows] = np.asarray(frames, dtype=np.float32)[rows][:, None, :]
        return self.stacked()

    def stacked(self) -> np.ndarray:
        assert self._frames is not None
        return self._frames.reshape(*self._frames.shape[:-2], -1).copy()

    @property
    def ready(self) -> bool:
        return self._frames is not None


# ---------------------------------------------------------------------------------------
# Action <-> velocity command


def action_to_velocity(robot: str, action: np.ndarray) -> tuple[float, float]:
    """Normalized action in [-1, 1]^2 -> (forward m/s, turn rad/s); clips first."""
    spec = ROBOTS[robot]
    forward, turn = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
    return float(forward) * spec.v_max, float(turn) * spec.omega_max


def velocity_to_action(robot: str, forward: float, turn: float) -> np.ndarray:
    """(forward m/s, turn rad/s) -> normalized action, clipped to [-1, 1]; NaN is an error."""
    if not (math.isfinite(forward) and math.isfinite(turn)):
        raise ValueError(f"non-finite velocity command ({forward}, {turn})")
    spec = ROBOTS[robot]
    # Clip in float64: a huge finite command is the limit, not a float32 overflow.
    action = np.clip([forward / spec.v_max, turn / spec.omega_max], -1.0, 1.0)
    return action.astype(np.float32)


# ---------------------------------------------------------------------------------------
# Robot-profile worlds (config/robots): one scan in metres, odometry, a goal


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


@dataclass(frozen=True)
class ProfileFrameLayout:
    """One frame of a profile world, in order: the scan's sectors (exp(-d), 0 where a sector
    sees nothing), the odometry twist (forward / max_linear_speed, turn / max_angular_speed)
    and, for the UM and critics only, the goal (min(distance, GOAL_RANGE_SCALE) /
    GOAL_RANGE_SCALE, cos bearing, sin bearing). No IMU, no magnetometer: what every Nav2
    robot publishes (`scan`, `odom`)."""

    profile: str
    goal: bool
    sectors: int = SCAN_SECTORS
    frame_stack: int = FRAME_STACK

    @property
    def frame_dim(self) -> int:
        return self.sectors + 2 + (3 if self.goal else 0)

    @property
    def stacked_dim(self) -> int:
        return self.frame_dim * self.frame_stack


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
