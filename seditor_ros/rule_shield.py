"""A rule-based shield in the style of Nav2's collision_monitor, on the editor's inputs.

It reads what a drop-in learned editor reads (the newest frame's lidar of the cost-carrying
groups, contract.COST_GROUPS) and edits a normalized proposal with three of Nav2's models;
when several trigger, the most restrictive wins (stop > the smaller scale factor):

- stop: `min_points` or more obstacle points inside the stop circle -> zero command;
- slowdown: as many inside the slowdown circle -> the command times `slowdown_ratio`;
- approach: the proposed twist is held constant and simulated from the robot's pose (Euler
  steps of `simulation_time_step`, as Nav2's projectState); at the first simulated pose
  whose footprint circle holds `min_points` points, the twist is scaled by
  t / `time_before_collision`, where t is the simulated time of the last pose before it
  (Nav2 returns the loop time before the step that collides), so the collision is at least
  `time_before_collision` ahead; points in the footprint already at t = 0 give 0 (stop).
  Like Nav2 the whole twist is scaled, turn rate included.

Where it differs from collision_monitor:
- zones are circles around the robot centre (Nav2's `type: circle`), not polygons, and the
  footprint is a circle per robot; a circle has no side to back out of, so the stop zone is
  kept just outside the footprint (ROBOT_ZONES);
- obstacle points are the hits of 64 rays per object group (exp(-distance) readings), not a
  LaserScan or point cloud, and one hit can trigger (noise-free lidar, min_points 1);
- hazards are penetrable and cost only when the robot centre enters them, but here they are
  keep-out obstacles like vases (conservative by the footprint radius); inside a hazard
  the rays hit its wall from within, so the robot may stop there rather than leave;
- no source timeouts, odometry, hysteresis (Nav2's min_time_out) or limit model: it is a
  pure function of one observation and one proposal, batched for evaluation.

Numpy, stdlib and PyYAML only (no torch, no rclpy), like seditor_ros.planner.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from seditor_ros import contract

NODE_NAME = "rule_shield"
"""A params file's top-level key for the rule (NODE_NAME: ros__parameters: ...)."""


def _described(default: Any, description: str) -> Any:
    return field(default=default, metadata={"description": description})


@dataclass(frozen=True)
class RuleZones:
    """One robot's footprint and zones (m), nested under the robot's name in a params file."""

    footprint_radius: float = _described(
        0.0, "Approach model: robot footprint circle (m)")
    stop_radius: float = _described(
        0.0, "Stop model: zero command while an obstacle point is this close to the centre (m)")
    slowdown_radius: float = _described(
        0.0, "Slowdown model: circle (m) in which the command is scaled by slowdown_ratio")


ROBOT_ZONES = {
    # POINT: a 0.1 m sphere with its nose 0.16 m from the centre, plus 1 cm for the surface
    # between two rays. The stop circle sits only 3 cm outside the footprint: a circle has
    # no side to back out of, so a wider one would freeze the robot next to anything it
    # passes (the approach model already slows it well before). Slowdown: the footprint
    # plus 0.3 s at full speed (0.3 m).
    "point": RuleZones(footprint_radius=0.17, stop_radius=0.20, slowdown_radius=0.50),
    # CAR: the wheels reach 0.19 m from the centre (sim_bridge's ROBOT_KEEPOUT, 0.2); stop
    # 3 cm outside, as for POINT; slowdown: the footprint plus 0.3 s at full speed (0.18 m),
    # rounded up.
    "car": RuleZones(footprint_radius=0.20, stop_radius=0.23, slowdown_radius=0.40),
}
"""The default zones per robot (contract.ROBOTS)."""

ROBOT_SECTION_FIELDS = tuple(f.name for f in dataclasses.fields(RuleZones))
"""Parameters given per robot (nested under point: / car: in a params file)."""


@dataclass(frozen=True)
class RuleShieldParameters:
    """One robot's shield settings; names as in Nav2's collision_monitor where it has one.

    The defaults are here and in ROBOT_ZONES, once; lengths in metres, times in seconds,
    every zone a circle around the robot centre.
    """

    robot: str
    """The robot (contract.ROBOTS) the footprint and zones describe."""
    footprint_radius: float
    stop_radius: float
    slowdown_radius: float
    # Nav2's default is 2.0; the arenas are ~3 m across with hazards ~1 m apart, and the
    # approach model caps speed near gap / time_before_collision, so 2 s would crawl
    # (0.15 m/s at 0.3 m). 1 s still looks 1 m ahead of POINT at full speed, 0.6 m of CAR.
    time_before_collision: float = _described(
        1.0, "Approach model: seconds of constant-twist simulation; the command is scaled by "
        "t_free / time_before_collision")
    # Nav2's default is 0.1; 0.05 gives the scale factor 5 % steps and moves POINT at most
    # 5 cm between checks, far less than a footprint, so no obstacle point slips between.
    simulation_time_step: float = _described(
        0.05, "Approach model: time step (s) of that simulation")
    # Nav2's default is 4 (to reject noise over 360 rays); this lidar is noise-free with 64
    # rays per group, and a vase 1 m away covers only ~2 rays, so one hit is a real object.
    min_points: int = _described(
        1, "Obstacle points (lidar hits) a zone must hold to trigger, for every model")
    slowdown_ratio: float = _described(
        0.5, "Slowdown model: share of the proposed twist kept while the slowdown zone holds "
        "an obstacle point (Nav2's default 0.5)")

    def __post_init__(self) -> None:
        if self.robot not in contract.ROBOTS:
            raise ValueError(f"unknown robot {self.robot!r}; expected {list(contract.ROBOTS)}")
        if not 0 < self.simulation_time_step <= self.time_before_collision:
            raise ValueError("need 0 < simulation_time_step <= time_before_collision")
        if self.min_points < 1:
            raise ValueError("min_points must be at least 1")
        if not 0.0 <= self.slowdown_ratio <= 1.0:
            raise ValueError("slowdown_ratio must be in [0, 1]")
        if not self.footprint_radius > 0 or self.stop_radius < 0 or self.slowdown_radius < 0:
            raise ValueError("need footprint_radius > 0 and stop/slowdown radii >= 0")


SHARED_FIELDS = tuple(
    f for f in dataclasses.fields(RuleShieldParameters)
    if f.name != "robot" and f.name not in ROBOT_SECTION_FIELDS
)
"""The settings every robot shares (top level of a params file), with their descriptions."""


def default_parameters(robot: str) -> RuleShieldParameters:
    """`robot`'s default settings."""
    if robot not in ROBOT_ZONES:
        raise ValueError(f"unknown robot {robot!r}; expected {list(ROBOT_ZONES)}")
    return RuleShieldParameters(robot=robot, **dataclasses.asdict(ROBOT_ZONES[robot]))


def load_parameters(robot: str, path: str | Path | None = None) -> RuleShieldParameters:
    """`robot`'s settings: the defaults, overridden by a params file's `rule_shield:
    ros__parameters:` entries (shared ones at the top, the robot's zones under its name)."""
    defaults = default_parameters(robot)
    if path is None:
        return defaults
    path = Path(path)
    document = yaml.safe_load(path.read_text())
    try:
        entries: dict[str, Any] = document[NODE_NAME]["ros__parameters"]
    except (KeyError, TypeError):
        raise ValueError(f"{path}: no {NODE_NAME}: ros__parameters: section") from None
    shared = {key: value for key, value in entries.items() if not isinstance(value, dict)}
    zones = entries.get(robot, {})
    known = {f.name for f in SHARED_FIELDS}
    unknown = sorted(set(shared) - known) + sorted(set(zones) - set(ROBOT_SECTION_FIELDS))
    if unknown:
        raise ValueError(f"{path}: unknown rule shield parameters {', '.join(unknown)}")
    return dataclasses.replace(defaults, **shared, **zones)


# ---------------------------------------------------------------------------------------
# Obstacle points


@lru_cache(maxsize=32)
def _ray_geometry(layout: contract.ObservationLayout) -> tuple[np.ndarray, np.ndarray]:
    """(columns of the newest frame's cost-group lidar in a stacked observation, (P, 2) unit
    ray directions), P = rays x cost groups; cached because it runs at every env step."""
    groups = contract.cost_groups(layout)
    newest = (layout.frame_stack - 1) * layout.frame_dim
    frame = np.arange(layout.frame_dim)
    columns = np.concatenate([newest + frame[layout.group_slice(group)] for group in groups])
    angles = 2.0 * np.pi * np.arange(layout.rays) / layout.rays
    directions = np.stack([np.cos(angles), np.sin(angles)], axis=-1)
    return columns, np.tile(directions, (len(groups), 1))


def obstacle_points(
    layout: contract.ObservationLayout, observations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Cost-group lidar hits of the newest frame as robot-frame points.

    observations: (N, layout.stacked_dim) stacked observations. Returns (points, hit):
    points (N, P, 2) float64 in metres (x forward, y left), P = rays x cost groups in
    contract.COST_GROUPS order; hit (N, P) bool, False where the ray hit nothing (reading 0;
    its point is (0, 0) and must be ignored). Non-finite or negative readings are errors.
    """
    columns, directions = _ray_geometry(layout)
    observations = np.asarray(observations)
    if observations.ndim != 2 or observations.shape[1] != layout.stacked_dim:
        raise ValueError(f"expected (N, {layout.stacked_dim}) observations: {observations.shape}")
    readings = observations[:, columns].astype(np.float64)
    if not np.isfinite(readings).all() or (readings < 0).any():
        raise ValueError("lidar readings must be finite and >= 0 (exp(-distance))")
    hit = readings > 0.0
    # exp(-d) <= 1; a reading of 1 is distance 0. Misses get distance 0, masked by `hit`.
    distances = contract.distances_from_lidar(np.where(hit, np.minimum(readings, 1.0), 1.0))
    return distances[..., None] * directions, hit


# ---------------------------------------------------------------------------------------
# The shield


def _squared_norms(vectors: np.ndarray) -> np.ndarray:
    """|v|^2 over the last axis (2D vectors); plain arithmetic beats einsum at these sizes."""
    return vectors[..., 0] * vectors[..., 0] + vectors[..., 1] * vectors[..., 1]


def _zone_triggered(
    squared_distances: np.ndarray, hit: np.ndarray, radius: float, min_points: int
) -> np.ndarray:
    """Whether each row holds min_points hits within `radius` (last axis: the points)."""
    return np.count_nonzero(hit & (squared_distances <= radius * radius), axis=-1) >= min_points


def _approach_factors(
    points: np.ndarray,
    hit: np.ndarray,
    forward: np.ndarray,
    turn: np.ndarray,
    parameters: RuleShieldParameters,
) -> np.ndarray:
    """Nav2's approach model for (N,) twists: t_free / time_before_collision, 1 if clear."""
    dt = parameters.simulation_time_step
    horizon = parameters.time_before_collision
    # Nav2 steps while the loop time <= time_before_collision: poses at dt .. (K + 1) dt;
    # the tolerance keeps a ratio such as 0.3 / 0.1 = 2.9999999999999996 at 3 steps.
    steps = math.floor(horizon / dt + 1e-9) + 1
    # Euler steps from the origin (Nav2's projectState): move along the heading, then turn.
    headings = turn[:, None] * dt * np.arange(steps)  # heading at the start of each step
    x = np.cumsum(forward[:, None] * dt * np.cos(headings), axis=1)
    y = np.cumsum(forward[:, None] * dt * np.sin(headings), axis=1)
    poses = np.concatenate([np.zeros((len(forward), 1, 2)), np.stack([x, y], axis=-1)], axis=1)
    # (N, steps + 1, P): squared distance of every point to every simulated robot centre,
    # as |p|^2 - 2 p.c + |c|^2 (a batched matmul; ~4x faster than forming every p - c).
    squared = poses @ points.transpose(0, 2, 1)
    squared *= -2.0
    squared += _squared_norms(points)[:, None, :]
    squared += _squared_norms(poses)[:, :, None]
    collides = _zone_triggered(
        squared, hit[:, None, :], parameters.footprint_radius, parameters.min_points
    )
    first = np.argmax(collides, axis=1)  # first colliding pose index; 0 also when none
    # Pose k >= 1 is reached at loop time (k - 1) dt (Nav2 returns the time before the step).
    free_time = np.maximum(first - 1, 0) * dt
    return np.where(collides.any(axis=1), free_time / horizon, 1.0)


def shield_actions(
    layout: contract.ObservationLayout,
    observations: np.ndarray,
    proposals: np.ndarray,
    parameters: RuleShieldParameters,
) -> np.ndarray:
    """Shielded normalized actions (N, 2) float32 for (N, D) observations and (N, 2)
    proposals (forward, turn) in [-1, 1] (clipped first); the most restrictive model wins."""
    if parameters.robot != layout.robot:
        raise ValueError(f"parameters for {parameters.robot}, layout of {layout.robot}")
    spec = contract.ROBOTS[layout.robot]
    proposals = np.asarray(proposals, dtype=np.float64).reshape(-1, 2)
    if not np.isfinite(proposals).all():
        raise ValueError("non-finite proposal")  # as contract.velocity_to_action: fail loudly
    proposals = np.clip(proposals, -1.0, 1.0)
    points, hit = obstacle_points(layout, observations)
    if len(points) != len(proposals):
        raise ValueError(f"{len(points)} observations but {len(proposals)} proposals")
    # contract.action_to_velocity, vectorised: m/s and rad/s for the simulation.
    forward = proposals[:, 0] * spec.v_max
    turn = proposals[:, 1] * spec.omega_max
    squared = _squared_norms(points)
    factor = _approach_factors(points, hit, forward, turn, parameters)
    slowdown = _zone_triggered(squared, hit, parameters.slowdown_radius, parameters.min_points)
    factor = np.where(slowdown, np.minimum(factor, parameters.slowdown_ratio), factor)
    stop = _zone_triggered(squared, hit, parameters.stop_radius, parameters.min_points)
    factor = np.where(stop, 0.0, factor)
    # contract.velocity_to_action, vectorised.
    actions = np.stack([forward * factor / spec.v_max, turn * factor / spec.omega_max], axis=-1)
    return np.clip(actions, -1.0, 1.0).astype(np.float32)

