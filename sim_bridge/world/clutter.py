"""Cluttered worlds for robot profiles: where a robot and its goal are, and the obstacles.

A layout is drawn per episode (BARN-style): a square arena walled in, with boxes,
cylinders and wall segments at random. Any two obstacles (and an obstacle and a wall) are
either joined (they overlap) or at least `gap_factor` × the robot's width apart, so the
narrowest passage is about 1.5× the robot's width; the goal is 3–8 m from the start and
reachable for the robot's width (a flood fill on an occupancy grid). Obstacles block: they
are solid in the physics.

Pure numpy: no MuJoCo here (clutter_env.py builds the model from a layout).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np

from seditor_ros import contract
from seditor_ros.profiles import Footprint

ARENA_HALF_SIZE = 5.0
"""m: the arena is the square |x|, |y| <= this, inside its boundary walls."""
WALL_THICKNESS = 0.1
OBSTACLE_HEIGHT = 0.5
GOAL_DISTANCE = (3.0, 8.0)
"""m: the goal's distance from the start, drawn uniformly."""
GOAL_TOLERANCE = 0.2
"""m: the episode succeeds when base_link is this close to the goal."""
KEEP_CLEAR = 0.3
"""m beyond the robot's circumscribed radius kept free of obstacles around start and goal."""
GRID_CELL = 0.05
"""m: the occupancy grid's cell for the spacing and reachability checks."""
MAX_TRIES = 200


@dataclass(frozen=True)
class ClutterLevel:
    obstacles: int
    """Obstacles placed (boundary walls aside)."""
    gap_factor: float = 1.5
    """The narrowest gap between two obstacles, as a multiple of the robot's width."""


LEVELS = dict(zip(contract.CLUTTER_LEVELS, (ClutterLevel(obstacles=12),
                                            ClutterLevel(obstacles=28)), strict=True))
"""Clutter1 is sparse, Clutter2 dense."""


@dataclass(frozen=True)
class Obstacle:
    """A box or wall segment (half sizes along its own x and y, turned by yaw) or a
    cylinder (radius in half_x)."""

    kind: Literal["box", "wall", "cylinder"]
    x: float
    y: float
    yaw: float
    half_x: float
    half_y: float = 0.0

    def distance(self, px: np.ndarray, py: np.ndarray) -> np.ndarray:
        """Distance (m) from each point to the obstacle's outline; 0 inside."""
        dx, dy = px - self.x, py - self.y
        if self.kind == "cylinder":
            return np.maximum(np.hypot(dx, dy) - self.half_x, 0.0)
        cos_yaw, sin_yaw = math.cos(self.yaw), math.sin(self.yaw)
        along, across = cos_yaw * dx + sin_yaw * dy, -sin_yaw * dx + cos_yaw * dy
        return np.hypot(np.maximum(np.abs(along) - self.half_x, 0.0),
                        np.maximum(np.abs(across) - self.half_y, 0.0))

    def covers(self, px: np.ndarray, py: np.ndarray, margin: float = 0.0) -> np.ndarray:
        """Which points lie within `margin` of the obstacle (its outline grown by margin)."""
        return self.distance(px, py) <= margin

    def wall_gap(self) -> float:
        """The gap (m) between the obstacle and the nearest boundary wall; <= 0 when it
        reaches into the wall (joined to it)."""
        if self.kind == "cylinder":
            extent = max(abs(self.x), abs(self.y)) + self.half_x
        else:
            cos_yaw, sin_yaw = math.cos(self.yaw), math.sin(self.yaw)
            extent = max(max(abs(self.x + cos_yaw * u - sin_yaw * v),
                             abs(self.y + sin_yaw * u + cos_yaw * v))
                         for u in (-self.half_x, self.half_x)
                         for v in (-self.half_y, self.half_y))
        return ARENA_HALF_SIZE - extent


@dataclass(frozen=True)
class ClutterLayout:
    robot: tuple[float, float, float]
    """Start pose (x, y, yaw) of base_link."""
    goal: tuple[float, float]
    obstacles: tuple[Obstacle, ...]


def boundary_walls() -> tuple[Obstacle, ...]:
    """The four walls around the arena."""
    half, reach = ARENA_HALF_SIZE + WALL_THICKNESS / 2, ARENA_HALF_SIZE + WALL_THICKNESS
    return (Obstacle("wall", half, 0.0, 0.0, WALL_THICKNESS / 2, reach),
            Obstacle("wall", -half, 0.0, 0.0, WALL_THICKNESS / 2, reach),
            Obstacle("wall", 0.0, half, 0.0, reach, WALL_THICKNESS / 2),
            Obstacle("wall", 0.0, -half, 0.0, reach, WALL_THICKNESS / 2))


class _Grid:
    """Cell centres of the arena's occupancy grid."""

    def __init__(self) -> None:
        cells = round(2 * ARENA_HALF_SIZE / GRID_CELL)
        centres = -ARENA_HALF_SIZE + GRID_CELL * (np.arange(cells) + 0.5)
        self.x, self.y = np.meshgrid(centres, centres, indexing="xy")

    def cell(self, x: float, y: float) -> tuple[int, int]:
        last = self.x.shape[0] - 1
        column = min(max(int((x + ARENA_HALF_SIZE) / GRID_CELL), 0), last)
        row = min(max(int((y + ARENA_HALF_SIZE) / GRID_CELL), 0), last)
        return row, column

    def window(self, obstacle: Obstacle, margin: float) -> tuple[slice, slice]:
        """The rows and columns of the cells that can lie within `margin` of the obstacle."""
        reach = math.hypot(obstacle.half_x, obstacle.half_y) + margin + GRID_CELL
        low_row, low_column = self.cell(obstacle.x - reach, obstacle.y - reach)
        high_row, high_column = self.cell(obstacle.x + reach, obstacle.y + reach)
        return slice(low_row, high_row + 1), slice(low_column, high_column + 1)

    def covered(self, obstacles: tuple[Obstacle, ...], margin: float = 0.0) -> np.ndarray:
        """The cells within `margin` of any of the obstacles."""
        mask = np.zeros(self.x.shape, dtype=bool)
        for obstacle in obstacles:
            window = self.window(obstacle, margin)
            mask[window] |= obstacle.covers(self.x[window], self.y[window], margin)
        return mask


_GRID = _Grid()


def reachable(free: np.ndarray, start: tuple[int, int], goal: tuple[int, int]) -> bool:
    """Whether a 4-connected path of free cells joins start and goal (a flood fill)."""
    if not (free[start] and free[goal]):
        return False
    reached = np.zeros_like(free)
    reached[start] = True
    while True:
        grown = reached.copy()
        grown[1:] |= reached[:-1]
        grown[:-1] |= reached[1:]
        grown[:, 1:] |= reached[:, :-1]
        grown[:, :-1] |= reached[:, 1:]
        grown &= free
        if grown[goal]:
            return True
        if np.array_equal(grown, reached):
            return False
        reached = grown


def sample_clutter_layout(level: int, footprint: Footprint,
                          rng: np.random.Generator) -> ClutterLayout:
    """A random layout of `level` for a robot of this footprint (raises if none is found)."""
    spec = LEVELS[level]
    width, radius = footprint.width, footprint.circumscribed_radius
    gap = spec.gap_factor * width
    clear = radius + KEEP_CLEAR
    inner = ARENA_HALF_SIZE - clear
    for _ in range(MAX_TRIES):
        start = rng.uniform(-inner, inner, 2)
        heading = rng.uniform(-math.pi, math.pi)
        distance = rng.uniform(*GOAL_DISTANCE)
        goal = start + distance * np.array([math.cos(heading), math.sin(heading)])
        if np.abs(goal).max() > inner:
            continue
        obstacles = _place_obstacles(spec.obstacles, gap, (start, goal), clear, rng)
        if len(obstacles) < spec.obstacles:
            continue  # crowded out: draw the whole layout again
        # Passable for the robot's width: cells farther than half a width from every
        # obstacle (and a cell's half-diagonal, for the grid's coarseness).
        free = ~_GRID.covered((*boundary_walls(), *obstacles),
                              margin=width / 2 + GRID_CELL * math.sqrt(0.5))
        if reachable(free, _GRID.cell(*start), _GRID.cell(*goal)):
            yaw = rng.uniform(-math.pi, math.pi)
            return ClutterLayout((float(start[0]), float(start[1]), float(yaw)),
                                 (float(goal[0]), float(goal[1])), tuple(obstacles))
    raise RuntimeError(f"no passable Clutter{level} layout in {MAX_TRIES} tries")


def _place_obstacles(count: int, gap: float, keep_clear: tuple[np.ndarray, ...],
                     clear: float, rng: np.random.Generator) -> list[Obstacle]:
    """Up to `count` obstacles; each one overlaps or stays at least `gap` from every other
    one and from the boundary walls."""
    placed: list[Obstacle] = []
    footprints: list[np.ndarray] = []
    attempts = 0
    while len(placed) < count and attempts < 50 * count:
        attempts += 1
        obstacle = _random_obstacle(rng)
        if any(obstacle.covers(np.array(point[0]), np.array(point[1]), clear)
               for point in keep_clear):
            continue
        if 0.0 < obstacle.wall_gap() < gap:
            continue  # too close to a boundary wall
        # The grid only holds cell centres: a cell's width more keeps the true gap >= `gap`.
        window = _GRID.window(obstacle, gap + GRID_CELL)
        distance = obstacle.distance(_GRID.x[window], _GRID.y[window])
        own, near = distance <= 0.0, distance <= gap + GRID_CELL
        if any((near & other[window]).any() and not (own & other[window]).any()
               for other in footprints):
            continue  # a gap narrower than `gap`
        placed.append(obstacle)
        footprint = np.zeros(_GRID.x.shape, dtype=bool)
        footprint[window] = own
        footprints.append(footprint)
    return placed


def _random_obstacle(rng: np.random.Generator) -> Obstacle:
    low = -ARENA_HALF_SIZE + 0.5
    x, y = rng.uniform(low, -low, 2)
    yaw = float(rng.uniform(-math.pi, math.pi))
    kind = rng.choice(("box", "cylinder", "wall"))
    if kind == "box":
        half_x, half_y = rng.uniform(0.1, 0.4, 2)
        return Obstacle("box", float(x), float(y), yaw, float(half_x), float(half_y))
    if kind == "cylinder":
        return Obstacle("cylinder", float(x), float(y), 0.0, float(rng.uniform(0.1, 0.3)))
    return Obstacle("wall", float(x), float(y), yaw, float(rng.uniform(0.5, 1.5)),
                    WALL_THICKNESS / 2)
