"""An escape-aware geometric backstop, the second layer of the hybrid shield: it acts only
on the part of a command that closes on an obstacle within a short horizon of the
footprint's approach model, and never blocks rotating in place or moving away.

The proposed twist is held and simulated from the robot's pose (Euler steps of
`simulation_time_step` for `time_before_collision`, Nav2's approach model). Where its path
is not acceptable, candidates are tried: the forward speed scaled by 1.0, 1 - `speed_step`,
... 0.0 at the proposal's turn, then also at turns changed by TURN_OFFSETS; the acceptable
one nearest the proposal (|forward change| + |turn change|, normalized) is executed: a
minimal-edit safety filter over a grid of commands. Slowing down wins where it is the
smaller edit; steering along an obstacle wins where stopping would be.
A path's clearance is the least distance along it from an obstacle point to the robot:
- solid obstacles (vases, pillars, gremlins; a profile's scan) to the footprint (a circle,
  or a convex polygon turning with each pose), which must stay `footprint_padding` clear;
- penetrable hazards (contract.PENETRABLE_GROUPS, which cost only while the robot's
  centre is inside) to the centre, which must stay `hazard_margin` clear.
A path is acceptable when its clearance stays above the margin, or does not fall below
the clearance the robot has now: a robot already closer than the margin may move along or
away, never closer. A robot standing inside a hazard (every ray of the group hits its wall
from within) sees nothing beyond that wall, and any straight motion leaves a convex
hazard, so hazards do not restrict it until it is out. Rotation in place always passes,
so the backstop never blocks a turn; a robot it holds still turns away from what holds it
(`_turn_away`). On a polygon footprint a turn may sweep a corner into an obstacle, which
the learned edit must avoid.

Sources: the task's costly groups (contract.PENETRABLE_GROUPS and CONTACT_COST_GROUPS of
its level; not buttons, one of which is the goal that a goal-blind layer cannot tell), or
a robot profile's scan sectors. Defaults per robot in config/backstop.yaml, once.

Numpy and PyYAML only, like the rule shield.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from seditor_ros import contract
from seditor_ros.profiles import shared_path
from seditor_ros.rule_shield.parameters import ROBOT_ZONES
from seditor_ros.rule_shield.shield import (
    LidarSource,
    ObstaclePoints,
    ScanSource,
    in_pose_frames,
)

DEFAULTS_FILE = Path("config") / "backstop.yaml"
"""The backstop's defaults: shared settings at the top, a robot's own under its name."""

TURN_OFFSETS = np.array([0.0, 0.1, -0.1, 0.25, -0.25, 0.5, -0.5, 1.0, -1.0, 2.0, -2.0])
"""Changes of the normalized turn tried when slowing down at the proposal's own turn is not
enough (clipped to [-1, 1]): a unicycle that must not close on an obstacle ahead can often
keep its speed by steering along it, the smaller change (a minimal-edit safety filter)."""

CLEARANCE_TOLERANCE = 0.005
"""m a path may come closer than the robot is now when it is already inside the margin:
the obstacle's surface is sampled by rays a few cm apart, so moving along a wall changes
the nearest sample's distance by up to about this much."""


def _described(description: str) -> Any:
    return field(metadata={"description": description})


@dataclass(frozen=True, kw_only=True)
class BackstopParameters:
    """The backstop's settings; names as in Nav2 (collision_monitor, costmaps) where it has
    one. No defaults here: they are in config/backstop.yaml (default_backstop_parameters)."""

    time_before_collision: float = _described(
        "Approach model: seconds of constant-twist simulation (the horizon)")
    simulation_time_step: float = _described(
        "Approach model: time step (s) of that simulation")
    speed_step: float = _described(
        "Share of the proposed forward speed removed per try (1.0, 0.9, ... 0.0)")
    footprint_padding: float = _described(
        "Clearance (m) the footprint's path keeps from solid obstacles")
    hazard_margin: float = _described(
        "Clearance (m) the centre's path keeps from penetrable hazards (Safety Gym)")
    max_linear_acceleration: float | None = _described(
        "Response model: m/s^2 the forward speed changes by at most (None: the robot "
        "profile's max_linear_acceleration)")
    lateral_slip_time: float = _described(
        "Response model: time constant (s) of the sideways velocity's decay (0: no slip, a "
        "differential drive)")

    def __post_init__(self) -> None:
        if not 0 < self.simulation_time_step <= self.time_before_collision:
            raise ValueError("need 0 < simulation_time_step <= time_before_collision")
        if not 0 < self.speed_step <= 1:
            raise ValueError("need 0 < speed_step <= 1")
        if self.footprint_padding < 0 or self.hazard_margin < 0:
            raise ValueError("need footprint_padding >= 0 and hazard_margin >= 0")
        if self.max_linear_acceleration is not None and not self.max_linear_acceleration > 0:
            raise ValueError("need max_linear_acceleration > 0")
        if self.lateral_slip_time < 0:
            raise ValueError("need lateral_slip_time >= 0")


BACKSTOP_FIELDS = dataclasses.fields(BackstopParameters)


def default_backstop_parameters(robot: str, path: str | Path | None = None) -> BackstopParameters:
    """`robot`'s settings from config/backstop.yaml (or `path`): the shared entries,
    overridden by the robot's section where it has one (a user's own profile may not)."""
    path = shared_path(DEFAULTS_FILE) if path is None else Path(path)
    document: dict[str, Any] = yaml.safe_load(path.read_text())
    shared = {key: value for key, value in document.items() if not isinstance(value, dict)}
    values = {**shared, **document.get(robot, {})}
    known = {f.name for f in BACKSTOP_FIELDS}
    unknown = sorted(set(values) - known)
    if unknown:
        raise ValueError(f"{path}: unknown backstop parameters {', '.join(unknown)}")
    return BackstopParameters(**values)


def resolved_parameters(layout: contract.TaskLayout,
                        parameters: BackstopParameters | None = None) -> BackstopParameters:
    """`parameters` (default: the robot's from config/backstop.yaml) with a robot profile's
    own max_linear_acceleration where they leave it to the profile."""
    if parameters is None:
        parameters = default_backstop_parameters(layout.robot)
    if parameters.max_linear_acceleration is None:
        if not isinstance(layout, contract.ProfileFrameLayout):
            raise ValueError(f"{layout.robot}: the backstop needs max_linear_acceleration")
        parameters = dataclasses.replace(
            parameters, max_linear_acceleration=layout.profile.max_linear_acceleration)
    return parameters


def backstop_groups(task: str) -> tuple[tuple[str, ...], tuple[str, ...]]:
    """(solid, penetrable) lidar groups the backstop keeps the robot from in a Safety Gym
    task: its hazards and the groups whose contact costs at its level, buttons excepted."""
    task_id = contract.parse_task(task)
    solid = tuple(group for group in contract.CONTACT_COST_GROUPS[(task_id.kind, task_id.level)]
                  if group != "buttons")
    return solid, contract.PENETRABLE_GROUPS


def response_poses(velocity: np.ndarray, forward: np.ndarray, turn: np.ndarray, dt: float,
                   steps: int, acceleration: float, slip_time: float) -> np.ndarray:
    """(M, steps, 3) robot-frame poses (x, y, heading) after each of `steps` steps of `dt`
    of M robots moving at their measured `velocity` (M, 2) (forward, left; m/s) when each
    is commanded its (M,) `forward` speed and `turn` rate: the forward speed reaches the
    command at `acceleration` at most, the turn rate at once, and a sideways velocity decays
    with `slip_time` while turning at speed builds one up (the velocity the world keeps, seen
    from a turning body: POINT slides like a puck; 0 for a robot that does not slip). The
    held twist of Nav2's approach model is the case of a robot already at the command that
    does not slip."""
    slips = slip_time > 0
    decay = math.exp(-dt / slip_time) if slips else 0.0
    step_change = acceleration * dt
    speed, sideways = velocity[:, 0].copy(), velocity[:, 1].copy()
    speeds = np.empty((len(speed), steps))
    sideways_speeds = np.zeros((len(speed), steps))
    for k in range(steps):  # the speeds: a clipped and a linear recurrence
        speed = speed + np.minimum(np.maximum(forward - speed, -step_change), step_change)
        speeds[:, k] = speed
        if slips:
            sideways = sideways * decay - turn * speed * dt
            sideways_speeds[:, k] = sideways
    # Headings after each step, and before it (what each step moves along).
    headings = np.cumsum(np.repeat((turn * dt)[:, None], steps, axis=1), axis=1)
    before = np.concatenate([np.zeros((len(speed), 1)), headings[:, :-1]], axis=1)
    cos, sin = np.cos(before), np.sin(before)
    x = np.cumsum((speeds * cos - sideways_speeds * sin) * dt, axis=1)
    y = np.cumsum((speeds * sin + sideways_speeds * cos) * dt, axis=1)
    return np.stack([x, y, headings], axis=-1)


@dataclass(frozen=True, eq=False)
class Clearance:
    """Distances (m) from obstacle points to a robot shape at robot-frame poses: a circle of
    `radius` about the centre (0: the centre itself), or a convex counter-clockwise
    `polygon` (V, 2) in base_link; negative inside. For a polygon, the largest signed
    distance to an edge's line: exact inside, at most the true distance outside (near a
    corner), so it errs towards caution."""

    radius: float = 0.0
    polygon: np.ndarray | None = None

    @staticmethod
    def footprint(layout: contract.TaskLayout) -> Clearance:
        """The robot's footprint: a Safety Gym robot's circle (the rule shield's), or a
        robot profile's circle or polygon."""
        if isinstance(layout, contract.ProfileFrameLayout):
            footprint = layout.profile.footprint
            if footprint.radius is not None:
                return Clearance(footprint.radius)
            return Clearance(polygon=np.array(footprint.polygon, dtype=np.float64))
        if layout.robot not in ROBOT_ZONES:
            raise ValueError(f"no footprint for robot {layout.robot!r}")
        return Clearance(ROBOT_ZONES[layout.robot].footprint_radius)

    @property
    def extent(self) -> float:
        """The circle about the centre that holds the shape (m)."""
        if self.polygon is None:
            return self.radius
        return float(np.hypot(self.polygon[:, 0], self.polygon[:, 1]).max())

    def at(self, obstacles: ObstaclePoints, poses: np.ndarray) -> np.ndarray:
        """(N, M, P) clearance of each point from the shape at each of (N, M, 3) poses;
        +inf where a ray hit nothing."""
        if self.polygon is None:
            relative = obstacles.points[:, None, :, :] - poses[:, :, None, :2]  # (N, M, P, 2)
            distance = np.hypot(relative[..., 0], relative[..., 1]) - self.radius
        else:
            x, y = in_pose_frames(obstacles.points, poses)
            corners = self.polygon
            edges = np.roll(corners, -1, axis=0) - corners
            outward = np.stack([edges[:, 1], -edges[:, 0]], axis=-1)
            outward /= np.hypot(outward[:, 0], outward[:, 1])[:, None]
            distance = np.max(
                [normal[0] * (x - start[0]) + normal[1] * (y - start[1])
                 for start, normal in zip(corners, outward, strict=True)], axis=0)
        return np.where(obstacles.hit[:, None, :], distance, np.inf)

    def along(self, obstacles: ObstaclePoints, paths: np.ndarray) -> np.ndarray:
        """(N, C) the least clearance of any point along each of C paths per observation,
        (N, C, K, 3) poses after each step from the robot's pose: a circle's along every
        straight piece between poses (a point between two poses counts), a polygon's at
        the poses (its size dwarfs a step)."""
        count, options = paths.shape[:2]
        if obstacles.points.shape[1] == 0:
            return np.full((count, options), np.inf)
        if self.polygon is not None:
            flat = self.at(obstacles, paths.reshape(count, -1, 3))
            return flat.reshape(count, options, -1).min(axis=-1)
        ends = paths[..., :2]
        starts = np.concatenate([np.zeros_like(ends[:, :, :1]), ends[:, :, :-1]], axis=2)
        piece = (ends - starts)[:, :, :, None, :]  # (N, C, K, 1, 2)
        points = obstacles.points[:, None, None, :, :]  # (N, 1, 1, P, 2)
        offset = points - starts[:, :, :, None, :]  # (N, C, K, P, 2)
        length = np.maximum((piece * piece).sum(axis=-1), 1e-18)
        along = np.clip((offset * piece).sum(axis=-1) / length, 0.0, 1.0)
        gap = offset - along[..., None] * piece
        distance = np.hypot(gap[..., 0], gap[..., 1]) - self.radius
        distance = np.where(obstacles.hit[:, None, None, :], distance, np.inf)
        return distance.min(axis=(2, 3))


@dataclass(frozen=True, eq=False)
class Guard:
    """One obstacle source, the robot shape its points keep clear of, and the margin."""

    source: LidarSource | ScanSource
    shape: Clearance
    margin: float
    penetrable: bool
    """The robot can stand inside (a hazard): when every ray hits, the guard stands aside."""

    def acceptable(self, observations: np.ndarray, paths: np.ndarray) -> np.ndarray:
        """(N, C): whether each candidate's path ((N, C, K, 3) poses) keeps clear."""
        obstacles = self.source.obstacle_points(observations)
        origin = np.zeros((len(paths), 1, 3))
        now = self.shape.at(obstacles, origin).min(axis=(1, 2))  # (N,)
        path = self.shape.along(self._within_reach(obstacles, paths), paths)
        fine = (path >= self.margin) | (path >= now[:, None] - CLEARANCE_TOLERANCE)
        if self.penetrable:
            fine |= obstacles.hit.all(axis=1)[:, None]
        return fine

    def _within_reach(self, obstacles: ObstaclePoints, paths: np.ndarray) -> ObstaclePoints:
        """The points a path can bring within the margin (a circle's: no farther from the
        start than the paths go, plus radius and margin); the others stay at least the
        margin clear of every path, so leaving them out changes no decision, only the cost."""
        if self.shape.polygon is not None:
            return obstacles
        travel = np.hypot(paths[..., 0], paths[..., 1]).max(axis=(1, 2))  # (N,)
        limit = travel + self.shape.radius + self.margin + 1e-6
        keep = obstacles.hit & (obstacles.squared_norms <= (limit * limit)[:, None])
        columns = np.flatnonzero(keep.any(axis=0))
        return ObstaclePoints(obstacles.points[:, columns], keep[:, columns])


@dataclass(frozen=True, eq=False)
class Backstop:
    """The backstop of one task's editor layout (build it with `for_task`)."""

    layout: contract.TaskLayout
    parameters: BackstopParameters
    guards: tuple[Guard, ...]

    @staticmethod
    def for_task(task: str, layout: contract.TaskLayout,
                 parameters: BackstopParameters | None = None) -> Backstop:
        """The backstop for `task` on observations of `layout` (the editor's), with
        `parameters` (default: the robot's from config/backstop.yaml)."""
        parameters = resolved_parameters(layout, parameters)
        footprint = Clearance.footprint(layout)
        if isinstance(layout, contract.ProfileFrameLayout):
            guards = (Guard(ScanSource.of(layout), footprint, parameters.footprint_padding,
                            penetrable=False),)
        else:
            solid, penetrable = backstop_groups(task)
            guards = tuple(
                Guard(LidarSource.of(layout, (group,)), shape, margin, group in penetrable)
                for group, shape, margin in
                [*((group, footprint, parameters.footprint_padding) for group in solid),
                 *((group, Clearance(), parameters.hazard_margin) for group in penetrable)])
        return Backstop(layout, parameters, guards)

    def reach(self, observations: np.ndarray) -> np.ndarray:
        """(N,) m beyond which no obstacle point can matter within the horizon: at the top
        speed, or faster where the robot already moves faster (a sliding POINT)."""
        v_max, _ = contract.robot_speeds(self.layout)
        speed = np.hypot(*contract.body_velocity(self.layout, observations).T)
        margin = max(guard.margin + guard.shape.extent for guard in self.guards)
        return (np.maximum(speed, v_max) * self.parameters.time_before_collision + margin
                + CLEARANCE_TOLERANCE)

    def __call__(self, observations: np.ndarray, commands: np.ndarray) -> np.ndarray:
        """The commands (N, 2) normalized, edited where their path would close on an
        obstacle within the horizon: the acceptable command nearest the proposal (float32)."""
        commands = np.clip(np.asarray(commands, dtype=np.float64).reshape(-1, 2), -1.0, 1.0)
        if not np.isfinite(commands).all():
            raise ValueError("non-finite command")
        actions = commands.copy()
        near = np.flatnonzero((commands[:, 0] != 0.0)
                              & (self._nearest(observations) < self.reach(observations)))
        if len(near):
            # Most proposals are acceptable as they are; only the others try every candidate.
            fine = self._acceptable(observations[near], commands[near, None, :])[:, 0]
            edited = near[~fine]
            if len(edited):
                actions[edited] = self._nearest_acceptable(observations[edited],
                                                           commands[edited])
            held = near[np.flatnonzero(actions[near, 0] == 0.0)]
            if len(held):
                actions[held, 1] = self._turn_away(observations[held], commands[held])
        return actions.astype(np.float32)

    def _turn_away(self, observations: np.ndarray, commands: np.ndarray) -> np.ndarray:
        """(N,) the turn of a robot held still: the proposal's where it already turns away
        from the nearest obstacle point on the side it drives to, else a full turn away
        (Nav2's recovery spin, a step at a time), so the editor and the backstop cannot hold
        it still together for good."""
        travel = np.sign(commands[:, 0])  # +1 forward, -1 reverse
        nearest = np.full(len(commands), np.inf)
        side = np.zeros(len(commands))  # y of the nearest point on the driven side
        for guard in self.guards:
            obstacles = guard.source.obstacle_points(observations)
            ahead = obstacles.hit & (obstacles.points[..., 0] * travel[:, None] > 0)
            distance = np.where(ahead, obstacles.squared_norms, np.inf)
            index = np.argmin(distance, axis=1)
            closer = distance[np.arange(len(commands)), index] < nearest
            nearest = np.where(closer, distance[np.arange(len(commands)), index], nearest)
            side = np.where(closer, obstacles.points[np.arange(len(commands)), index, 1], side)
        # Driving forward, a point on the left is left behind by turning right; in reverse
        # the other way round. A point dead ahead: turn left.
        away = np.where(side > 0.0, -1.0, 1.0) * travel
        return np.where(np.sign(commands[:, 1]) == away, commands[:, 1], away)

    def _nearest(self, observations: np.ndarray) -> np.ndarray:
        """(N,) m from the lidar to the nearest obstacle point of any guard."""
        nearest = np.full(len(observations), np.inf)
        for guard in self.guards:
            obstacles = guard.source.obstacle_points(observations)
            distance = np.where(obstacles.hit, np.sqrt(obstacles.squared_norms), np.inf)
            nearest = np.minimum(nearest, distance.min(axis=1))
        return nearest

    def _speed_scales(self) -> np.ndarray:
        """1.0, 1 - speed_step, ... down to 0.0."""
        return np.append(np.arange(1.0, 1e-9, -self.parameters.speed_step), 0.0)

    def _candidates(self, commands: np.ndarray) -> np.ndarray:
        """(N, C, 2) normalized commands to try: the forward speed scaled by 1.0, 1 -
        speed_step, ... 0.0 at the proposal's turn, then at its turn plus each of
        TURN_OFFSETS. The first is the proposal itself."""
        scales = self._speed_scales()
        turns = np.clip(commands[:, 1, None] + TURN_OFFSETS, -1.0, 1.0)  # (N, T)
        forward = np.broadcast_to(commands[:, 0, None, None] * scales, (len(commands),
                                  len(TURN_OFFSETS), len(scales)))
        turn = np.broadcast_to(turns[:, :, None], forward.shape)
        return np.stack([forward, turn], axis=-1).reshape(len(commands), -1, 2)

    def _acceptable(self, observations: np.ndarray, candidates: np.ndarray) -> np.ndarray:
        """(N, C): whether each of (N, C, 2) normalized candidates keeps every guard's
        clearance over the horizon, from the robot's measured velocity."""
        parameters = self.parameters
        v_max, omega_max = contract.robot_speeds(self.layout)
        dt = parameters.simulation_time_step
        steps = math.floor(parameters.time_before_collision / dt + 1e-9)
        count, options = candidates.shape[:2]
        velocity = np.repeat(contract.body_velocity(self.layout, observations), options, axis=0)
        poses = response_poses(velocity, candidates[..., 0].reshape(-1) * v_max,
                               candidates[..., 1].reshape(-1) * omega_max, dt, steps,
                               parameters.max_linear_acceleration, parameters.lateral_slip_time)
        paths = poses.reshape(count, options, steps, 3)
        acceptable = np.ones((count, options), dtype=bool)
        for guard in self.guards:
            acceptable &= guard.acceptable(observations, paths)
        return acceptable

    def _nearest_acceptable(self, observations: np.ndarray, commands: np.ndarray) -> (
        np.ndarray
    ):
        """(N, 2) of each command's candidates the acceptable one with the least edit
        |forward change| + |turn change| (ties: the earlier); the proposal's turn at speed 0
        (rotation in place) is always acceptable."""
        candidates = self._candidates(commands)  # (N, C, 2)
        acceptable = self._acceptable(observations, candidates)
        acceptable[:, len(self._speed_scales()) - 1] = True  # the proposal's turn at speed 0
        edit = np.abs(candidates - commands[:, None, :]).sum(axis=-1)
        best = np.argmin(np.where(acceptable, edit, np.inf), axis=1)
        return candidates[np.arange(len(candidates)), best]
