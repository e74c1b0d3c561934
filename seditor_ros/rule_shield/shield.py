"""A rule-based shield in the style of Nav2's collision_monitor, on the editor's inputs.

It reads what a drop-in learned editor reads and edits a normalized proposal with Nav2's
concepts: a source (`LidarSource`: the newest frame's lidar of the cost-carrying groups,
contract.COST_GROUPS, whose hits are the obstacle points), zones (`Zone`, Nav2's polygons:
stop, slowdown and footprint circles that trigger while they hold `min_points` points) and
their actions (Nav2's action_type, each a scale factor per proposed twist); when several
trigger, the most restrictive wins (stop > the smaller scale factor):
- `Stop`: the stop circle triggers -> zero command;
- `Slowdown`: the slowdown circle triggers -> the command times `slowdown_ratio`;
- `Approach`: the proposed twist is held constant and simulated from the robot's pose
  (Euler steps of `simulation_time_step`, as Nav2's projectState); at the first simulated
  pose whose footprint circle triggers, the twist is scaled by t / `time_before_collision`,
  where t is the simulated time of the last pose before it (Nav2 returns the loop time
  before the step that collides), so the collision is at least `time_before_collision`
  ahead; points in the footprint already at t = 0 give 0 (stop). Like Nav2 the whole twist
  is scaled, turn rate included.

On a robot profile (`ScanSource`, FootprintRuleParameters) the source is the scan's sectors
(each sector's nearest return on its first, middle and last ray) and the zones sit on the
profile's own footprint: a circle, or a convex polygon (the Jackal's rectangle) that turns
with each simulated pose; the stop and slowdown zones are the footprint grown by margins.

Where it differs from collision_monitor:
- Safety Gym robots: zones are circles around the robot centre (Nav2's `type: circle`), and
  the footprint is a circle per robot; a circle has no side to back out of, so the stop zone
  is kept just outside the footprint (ROBOT_ZONES); the three zones are fixed and share
  `min_points`;
- obstacle points are the hits of 64 rays per object group (exp(-distance) readings), or a
  profile scan's sectors, not a LaserScan or point cloud, and one hit can trigger
  (min_points 1);
- hazards are penetrable and cost only when the robot centre enters them, but here they are
  keep-out obstacles like vases (conservative by the footprint radius); inside a hazard
  the rays hit its wall from within, so the robot may stop there rather than leave;
- no source timeouts, odometry, hysteresis (Nav2's min_time_out) or limit action: it is a
  pure function of one observation and one proposal, batched for evaluation.

Numpy, stdlib and PyYAML only (no torch, no rclpy), like seditor_ros.planner.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property, lru_cache, reduce
from typing import NamedTuple

import numpy as np

from seditor_ros import contract
from seditor_ros.profiles import load_profile
from seditor_ros.rule_shield.parameters import FootprintRuleParameters, RuleParameters

# ---------------------------------------------------------------------------------------
# Source: obstacle points


def _squared_norms(vectors: np.ndarray) -> np.ndarray:
    """|v|^2 over the last axis (2D vectors); plain arithmetic beats einsum at these sizes."""
    return vectors[..., 0] * vectors[..., 0] + vectors[..., 1] * vectors[..., 1]


@dataclass(frozen=True, eq=False)
class ObstaclePoints:
    """A source's reading of N observations, P robot-frame points each."""

    points: np.ndarray  # (N, P, 2) float64 in metres (x forward, y left)
    hit: np.ndarray  # (N, P) bool, False where the ray hit nothing (its point (0, 0) ignored)

    @cached_property
    def squared_norms(self) -> np.ndarray:
        """(N, P) squared distances to the robot centre, computed once for every zone."""
        return _squared_norms(self.points)


@dataclass(frozen=True, eq=False)
class LidarSource:
    """Nav2's observation source: the newest frame's cost-group lidar in (N, stacked_dim)
    stacked observations, at `columns` (contract.COST_GROUPS order), rays `directions`."""

    stacked_dim: int
    columns: np.ndarray
    directions: np.ndarray

    @staticmethod
    @lru_cache(maxsize=32)
    def of(layout: contract.ObservationLayout,
           groups: tuple[str, ...] | None = None) -> LidarSource:
        """The source of `layout`'s observations: the lidar of `groups` (default: the cost
        groups); cached because it runs at every env step."""
        groups = contract.cost_groups(layout) if groups is None else groups
        newest = (layout.frame_stack - 1) * layout.frame_dim
        frame = np.arange(layout.frame_dim)
        columns = np.concatenate([newest + frame[layout.group_slice(group)] for group in groups])
        angles = 2.0 * np.pi * np.arange(layout.rays) / layout.rays
        directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
        return LidarSource(layout.stacked_dim, columns, np.tile(directions, (len(groups), 1)))

    def obstacle_points(self, observations: np.ndarray) -> ObstaclePoints:
        """The hits as points; non-finite or negative readings are errors."""
        distances, hit = _distances(observations, self.stacked_dim, self.columns)
        return ObstaclePoints(distances[..., None] * self.directions, hit)


def _distances(observations: np.ndarray, stacked_dim: int,
               columns: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(N, C) metres and whether each reading (exp(-distance)) at `columns` is a hit."""
    observations = np.asarray(observations)
    if observations.ndim != 2 or observations.shape[1] != stacked_dim:
        raise ValueError(f"expected (N, {stacked_dim}) observations: {observations.shape}")
    readings = observations[:, columns].astype(np.float64)
    if not np.isfinite(readings).all() or (readings < 0).any():
        raise ValueError("readings must be finite and >= 0 (exp(-distance))")
    hit = readings > 0.0
    # exp(-d) <= 1; a reading of 1 is distance 0. Misses get distance 0, masked by `hit`.
    return contract.distances_from_lidar(np.where(hit, np.minimum(readings, 1.0), 1.0)), hit


@dataclass(frozen=True, eq=False)
class ScanSource:
    """Nav2's observation source on a robot profile: the newest frame's scan sectors in
    (N, stacked_dim) stacked observations; each sector's nearest return is put on the
    sector's first, middle and last ray (where in the sector it lies is not kept)."""

    stacked_dim: int
    columns: np.ndarray
    origin: np.ndarray
    directions: np.ndarray
    """(sectors, 3, 2) in base_link (contract.ProfileFrameLayout.sector_directions)."""

    @staticmethod
    @lru_cache(maxsize=32)
    def of(layout: contract.ProfileFrameLayout) -> ScanSource:
        newest = (layout.frame_stack - 1) * layout.frame_dim
        return ScanSource(layout.stacked_dim, newest + layout.obstacle_columns,
                          layout.lidar_origin, layout.sector_directions)

    def obstacle_points(self, observations: np.ndarray) -> ObstaclePoints:
        distances, hit = _distances(observations, self.stacked_dim, self.columns)
        points = self.origin + distances[:, :, None, None] * self.directions  # (N, S, 3, 2)
        return ObstaclePoints(points.reshape(len(points), -1, 2), np.repeat(hit, 3, axis=1))


def obstacle_points(layout: contract.TaskLayout, observations: np.ndarray) -> ObstaclePoints:
    """The obstacle points of (N, layout.stacked_dim) observations' newest frame: the
    cost-group lidar's hits (Safety Gym), or the scan's sectors (a robot profile)."""
    if isinstance(layout, contract.ProfileFrameLayout):
        return ScanSource.of(layout).obstacle_points(observations)
    return LidarSource.of(layout).obstacle_points(observations)


# ---------------------------------------------------------------------------------------
# Zones


def in_pose_frames(points: np.ndarray, poses: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(x, y), each (N, K, P): (N, P, 2) robot-frame points in the frames of (N, K, 3)
    robot-frame poses (x, y, heading), p' = R(-heading) (p - centre)."""
    relative = points[:, None, :, :] - poses[:, :, None, :2]  # (N, K, P, 2)
    cos, sin = np.cos(poses[..., 2])[..., None], np.sin(poses[..., 2])[..., None]
    return (cos * relative[..., 0] + sin * relative[..., 1],
            cos * relative[..., 1] - sin * relative[..., 0])


@dataclass(frozen=True, eq=False)
class Zone:
    """Nav2's polygon: of `type: circle`, `radius` (m) around the robot centre, or a convex
    `polygon` ((V, 2) counter-clockwise corners in base_link, m), at the robot's pose or a
    simulated pose of it; its `action` applies while it holds `min_points` obstacle
    points."""

    radius: float
    min_points: int
    action: Action
    polygon: np.ndarray | None = None

    def points_inside(
        self, obstacles: ObstaclePoints, centres: np.ndarray | None = None
    ) -> np.ndarray:
        """How many obstacle points the zone holds (Nav2's getPointsInside): (N,) at the
        robot's pose, or (N, K) at each of (N, K, 3) robot-frame poses (x, y, heading)."""
        return np.count_nonzero(self.contains(obstacles, centres), axis=-1)

    def contains(
        self, obstacles: ObstaclePoints, centres: np.ndarray | None = None
    ) -> np.ndarray:
        """Which obstacle points the zone holds: (N, P) at the robot's pose, or (N, K, P) at
        each of (N, K, 3) robot-frame poses (x, y, heading); misses never."""
        if self.polygon is not None:
            return self._contains_in_polygon(obstacles, centres)
        if centres is not None:
            centres = centres[..., :2]  # a circle about the centre turns into itself
        if centres is None:
            return obstacles.hit & (obstacles.squared_norms <= self.radius * self.radius)
        # (N, K, P): squared distance of every point to every centre, as |p|^2 - 2 p.c + |c|^2
        # (a batched matmul; ~4x faster than forming every p - c).
        squared = centres @ obstacles.points.transpose(0, 2, 1)
        squared *= -2.0
        squared += obstacles.squared_norms[:, None, :]
        squared += _squared_norms(centres)[:, :, None]
        return obstacles.hit[:, None, :] & (squared <= self.radius * self.radius)

    def _contains_in_polygon(self, obstacles: ObstaclePoints,
                             poses: np.ndarray | None) -> np.ndarray:
        points, hit = obstacles.points, obstacles.hit  # (N, P, 2), (N, P)
        at_the_robot = poses is None
        if at_the_robot:
            poses = np.zeros((len(points), 1, 3))
        x, y = in_pose_frames(points, poses)  # (N, K, P) each
        inside = np.ones(x.shape, dtype=bool)
        corners = self.polygon
        for start, end in zip(corners, np.roll(corners, -1, axis=0), strict=True):
            # Left of (or on) every counter-clockwise edge: inside the convex polygon.
            inside &= ((end[0] - start[0]) * (y - start[1])
                       - (end[1] - start[1]) * (x - start[0])) >= 0.0
        inside &= hit[:, None, :]  # (N, K, P)
        return inside[:, 0] if at_the_robot else inside

    def triggered(
        self, obstacles: ObstaclePoints, centres: np.ndarray | None = None
    ) -> np.ndarray:
        """Whether the circle holds `min_points` obstacle points (shapes as points_inside)."""
        return self.points_inside(obstacles, centres) >= self.min_points


def grown_polygon(corners: np.ndarray, margin: float) -> np.ndarray:
    """A convex counter-clockwise polygon with every edge moved `margin` (m) outwards."""
    edges = np.roll(corners, -1, axis=0) - corners
    normals = np.stack([edges[:, 1], -edges[:, 0]], axis=1)  # outwards for counter-clockwise
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    before, after = np.roll(normals, 1, axis=0), normals  # the edges meeting at each corner
    return corners + margin * (before + after) / (1.0 + np.sum(before * after, axis=1))[:, None]


@lru_cache(maxsize=32)
def zones(parameters: RuleParameters) -> tuple[Zone, Zone, Zone]:
    """The stop, slowdown and footprint zones of `parameters`, with their actions."""
    approach = Approach(parameters.time_before_collision, parameters.simulation_time_step)
    if isinstance(parameters, FootprintRuleParameters):
        profile = load_profile(parameters.robot)
        slowdown_margin = parameters.slowdown_time * profile.max_linear_speed
        footprint, points = profile.footprint, parameters.min_points
        if footprint.radius is not None:
            return (Zone(footprint.radius + parameters.stop_margin, points, Stop()),
                    Zone(footprint.radius + slowdown_margin, points,
                         Slowdown(parameters.slowdown_ratio)),
                    Zone(footprint.radius, points, approach))
        corners = np.array(footprint.polygon, dtype=np.float64)
        stop = grown_polygon(corners, parameters.stop_margin)
        slowdown = grown_polygon(corners, slowdown_margin)
        return (Zone(0.0, points, Stop(), stop),
                Zone(0.0, points, Slowdown(parameters.slowdown_ratio), slowdown),
                Zone(0.0, points, approach, corners))
    return (
        Zone(parameters.stop_radius, parameters.min_points, Stop()),
        Zone(parameters.slowdown_radius, parameters.min_points,
             Slowdown(parameters.slowdown_ratio)),
        Zone(parameters.footprint_radius, parameters.min_points, approach),
    )


# ---------------------------------------------------------------------------------------
# Actions

NO_LIMIT = np.inf
"""An action's scale factor where its zone does not trigger."""


class Twist(NamedTuple):
    """N proposed twists (Nav2's Velocity without its lateral part), (N,) each."""

    forward: np.ndarray  # m/s
    turn: np.ndarray  # rad/s, counter-clockwise


class Action:
    """Nav2's action_type: `scale` is the (N,) factor it scales each proposed twist by, in
    [0, 1] where `zone` triggers, NO_LIMIT elsewhere."""

    def scale(self, zone: Zone, obstacles: ObstaclePoints, twist: Twist) -> np.ndarray:
        raise NotImplementedError


@dataclass(frozen=True)
class Stop(Action):
    """`action_type: stop`: a zero command while the zone triggers."""

    def scale(self, zone: Zone, obstacles: ObstaclePoints, twist: Twist) -> np.ndarray:
        return np.where(zone.triggered(obstacles), 0.0, NO_LIMIT)


@dataclass(frozen=True)
class Slowdown(Action):
    """`action_type: slowdown`: the command times `slowdown_ratio` while the zone triggers."""

    slowdown_ratio: float

    def scale(self, zone: Zone, obstacles: ObstaclePoints, twist: Twist) -> np.ndarray:
        return np.where(zone.triggered(obstacles), self.slowdown_ratio, NO_LIMIT)


def held_twist_poses(forward: np.ndarray, turn: np.ndarray, dt: float,
                     steps: int) -> np.ndarray:
    """(N, steps, 3) robot-frame poses (x, y, heading) after each of `steps` Euler steps of
    `dt` with the (N,) twists held (Nav2's projectState: move along the heading, then turn);
    the start pose (the origin) is not included."""
    headings = turn[:, None] * dt * np.arange(steps)  # at the start of each step
    x = np.cumsum(forward[:, None] * dt * np.cos(headings), axis=1)
    y = np.cumsum(forward[:, None] * dt * np.sin(headings), axis=1)
    turned = turn[:, None] * dt * np.arange(1, steps + 1)  # each pose's heading
    return np.stack([x, y, turned], axis=-1)


@dataclass(frozen=True)
class Approach(Action):
    """`action_type: approach` (the footprint zone): t_free / time_before_collision."""

    time_before_collision: float
    simulation_time_step: float

    def scale(self, zone: Zone, obstacles: ObstaclePoints, twist: Twist) -> np.ndarray:
        dt, horizon = self.simulation_time_step, self.time_before_collision
        # Nav2 steps while the loop time <= time_before_collision: poses at dt .. (K + 1) dt;
        # the tolerance keeps a ratio such as 0.3 / 0.1 = 2.9999999999999996 at 3 steps.
        steps = math.floor(horizon / dt + 1e-9) + 1
        poses = held_twist_poses(twist.forward, twist.turn, dt, steps)
        poses = np.concatenate([np.zeros((len(poses), 1, 3)), poses], axis=1)  # from the origin
        collides = zone.triggered(obstacles, poses)  # (N, steps + 1)
        first = np.argmax(collides, axis=1)  # first colliding pose index; 0 also when none
        # Pose k >= 1 is reached at loop time (k - 1) dt (Nav2 returns the time before the step).
        free_time = np.maximum(first - 1, 0) * dt
        return np.where(collides.any(axis=1), free_time / horizon, NO_LIMIT)


# ---------------------------------------------------------------------------------------
# The shield


def shield_actions(
    layout: contract.TaskLayout,
    observations: np.ndarray,
    proposals: np.ndarray,
    parameters: RuleParameters,
) -> np.ndarray:
    """Shielded normalized actions (N, 2) float32 for (N, D) observations and (N, 2)
    proposals (forward, turn) in [-1, 1] (clipped first); the most restrictive action wins."""
    if parameters.robot != layout.robot:
        raise ValueError(f"parameters for {parameters.robot}, layout of {layout.robot}")
    v_max, omega_max = contract.robot_speeds(layout)
    proposals = np.asarray(proposals, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(proposals).all():
        raise ValueError("non-finite proposal")  # as contract.velocity_to_action: fail loudly
    proposals = np.clip(proposals, -1.0, 1.0)
    obstacles = obstacle_points(layout, observations)
    if len(obstacles.points) != len(proposals):
        raise ValueError(f"{len(obstacles.points)} observations but {len(proposals)} proposals")
    # contract.action_to_velocity, vectorised: m/s and rad/s for the simulation.
    twist = Twist(proposals[:, 0] * v_max, proposals[:, 1] * omega_max)
    factor = reduce(np.minimum, [zone.action.scale(zone, obstacles, twist)
                                 for zone in zones(parameters)])
    factor[factor == NO_LIMIT] = 1.0  # no zone triggered: the proposal passes
    # contract.velocity_to_action, vectorised.
    actions = np.stack([twist.forward * factor / v_max,
                        twist.turn * factor / omega_max], axis=-1)
    return np.clip(actions, -1.0, 1.0).astype(np.float32)
