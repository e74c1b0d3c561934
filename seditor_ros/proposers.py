"""Foreign proposal sources: what a user may put in front of the shield instead of its UM.

Each proposes normalized actions (N, 2) for a batch of stacked observations, one row per
env, and is told which rows start a new episode (`episode_start`, as Stable-Baselines3 tells
recurrent policies). In the Safety Gym tasks none of them looks at obstacles: they stand for
the naive planner, the person with a joystick and the open-loop command a shield must make
safe. The robot-profile worlds add the naive goal follower and a Nav2-like local planner
that avoids obstacles, imperfectly (PROFILE_PROPOSERS). Pure numpy, no
torch, no rclpy: the trainer mixes them into its rollouts and seditor-eval measures the
editor behind each.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from seditor_ros import contract
from seditor_ros.contract import ObservationLayout
from seditor_ros.planner import goal_seeking_action, pursuit_action

TELEOP_TIME_CONSTANT_S = 1.0
"""A teleoperator's command drifts back to cruising within about a second."""
TELEOP_CRUISE = (0.5, 0.0)
"""The mean a teleoperator's command drifts towards: half speed ahead, no turn."""
TELEOP_SPREAD = (0.45, 0.5)
"""Stationary standard deviation of the teleop command (forward, turn)."""
ARC_FORWARD = (0.3, 1.0)
"""Range of the constant forward command of an arc (drawn per episode)."""
ARC_TURN = (-0.5, 0.5)
"""Range of the constant turn command of an arc (drawn per episode)."""


class Proposer:
    """A batch of independent proposal streams, one per env. Row i draws from its own
    generator seeded (seed, i), so env i's k-th episode gets the same proposals however the
    episodes of the other envs go (shielded and unshielded runs see the same arcs)."""

    def __init__(self, seed: int = 0) -> None:
        self.seed = seed
        self.rngs: list[np.random.Generator] = []

    def rows(self, count: int, episode_start: np.ndarray) -> np.ndarray:
        """`episode_start`, all True on the first call (or when the batch size changes)."""
        if len(self.rngs) != count:
            self.rngs = [np.random.default_rng([self.seed, row]) for row in range(count)]
            return np.ones(count, dtype=bool)
        return np.asarray(episode_start, dtype=bool)

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        raise NotImplementedError


class PlannerProposer(Proposer):
    """The scripted goal-seeking planner (seditor_ros.planner): stateless."""

    def __init__(self, layout: ObservationLayout) -> None:
        super().__init__()
        self.layout = layout

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        return goal_seeking_action(self.layout, observations)


class TeleopProposer(Proposer):
    """A teleop-like random walk: an Ornstein-Uhlenbeck process per env that drifts towards
    TELEOP_CRUISE with TELEOP_SPREAD, starting from a fresh draw each episode."""

    def __init__(self, control_dt: float, seed: int = 0) -> None:
        super().__init__(seed)
        self.pull = control_dt / TELEOP_TIME_CONSTANT_S
        self.cruise = np.array(TELEOP_CRUISE)
        self.spread = np.array(TELEOP_SPREAD)
        # Stationary variance of x += pull (cruise - x) + noise is noise² / (2 pull - pull²).
        self.noise = self.spread * np.sqrt(2.0 * self.pull - self.pull**2)
        self.command = np.zeros((0, 2))

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        starts = self.rows(len(observations), episode_start)
        if len(self.command) != len(observations):
            self.command = np.zeros((len(observations), 2))
        draws = np.stack([rng.standard_normal(4) for rng in self.rngs])
        fresh = self.cruise + self.spread * draws[:, :2]
        self.command[starts] = fresh[starts]
        self.command += self.pull * (self.cruise - self.command) + self.noise * draws[:, 2:]
        np.clip(self.command, -1.0, 1.0, out=self.command)
        return self.command.astype(np.float32)


class ArcProposer(Proposer):
    """A constant command per episode (forward in ARC_FORWARD, turn in ARC_TURN): it drives
    a circle and never seeks the goal, so an editor that makes it succeed is driving."""

    def __init__(self, seed: int = 0) -> None:
        super().__init__(seed)
        self.command = np.zeros((0, 2), dtype=np.float32)

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        starts = self.rows(len(observations), episode_start)
        if len(self.command) != len(observations):
            self.command = np.zeros((len(observations), 2), dtype=np.float32)
        for row in np.flatnonzero(starts):
            rng = self.rngs[row]
            self.command[row] = (rng.uniform(*ARC_FORWARD), rng.uniform(*ARC_TURN))
        return self.command.copy()


FOREIGN_PROPOSERS: dict[str, Callable[[ObservationLayout, int], Proposer]] = {
    "planner": lambda layout, seed: PlannerProposer(layout),
    "teleop": lambda layout, seed: TeleopProposer(layout.control_dt, seed),
    "arc": lambda layout, seed: ArcProposer(seed),
}
"""name -> factory(layout, seed) of every proposal source that is not the checkpoint's UM."""


# ---------------------------------------------------------------------------------------
# Proposers for the robot-profile worlds (contract.ProfileFrameLayout with the goal)

@dataclass(frozen=True)
class DwaMistuning:
    """How the Nav2-like planner is mistuned, as a real stack slightly is."""

    footprint_share: float = 0.8
    """Its footprint radius as a share of the robot's circumscribed radius: a bit too small,
    so it cuts corners."""
    sensor_delay_steps: int = 1
    """Control steps the scan it plans on is old (1 to the frame stack's length - 1)."""


DWA_MISTUNING: dict[str, DwaMistuning] = {
    "turtlebot3_burger": DwaMistuning(footprint_share=0.755, sensor_delay_steps=1),
    "jackal": DwaMistuning(footprint_share=0.553, sensor_delay_steps=1),
}
"""Per shipped profile, set so that the planner alone meets the calibration targets on the
sparse world (docs/training.md, "Robot-profile worlds"); any other profile gets
DwaMistuning()."""
DWA_HORIZON_S = 1.2
"""s of constant-twist motion each candidate is simulated for."""
DWA_WINDOW_S = 0.3
"""s of the profile's accelerations around the current twist that the candidates span."""
DWA_SAMPLES = (6, 11)
"""Candidate forward speeds and turn rates."""
@dataclass(frozen=True)
class DwaWeights:
    """How much each of the planner's critics counts."""

    progress: float = 1.0
    """The closest approach to the goal over the horizon, per the most possible."""
    heading: float = 0.3
    """Facing the goal at the horizon's end (its cosine)."""
    clearance: float = 0.2
    """The clearance from the scan, capped at DWA_CLEARANCE_CAP, per that cap."""
    speed: float = 0.1
    """Forward speed, per the robot's maximum."""


DWA_WEIGHTS = DwaWeights()
DWA_CLEARANCE_CAP = 0.5
"""m: clearance beyond this scores no better."""
DWA_OPEN_RANGE = 1.5
"""m: a sector clear this far is a gap the planner may steer for."""
DWA_ARRIVAL_S = 1.0
"""s: near the goal the planner drives no faster than reaches it in this time."""


def profile_goal(layout: contract.ProfileFrameLayout,
                 frames: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(distance m, bearing rad) of the goal from the newest of each env's stacked frames."""
    goal = frames[:, -1, layout.frame_dim - 3:]
    distance = goal[:, 0] * contract.GOAL_RANGE_SCALE
    return distance, np.arctan2(goal[:, 2], goal[:, 1])


def _needs_goal(layout: contract.ProfileFrameLayout) -> contract.ProfileFrameLayout:
    if not layout.goal:
        raise ValueError("a profile proposer steers for the goal: it needs the layout with it")
    return layout


class FollowerProposer(Proposer):
    """The naive goal follower: pure pursuit of the goal, blind to obstacles."""

    def __init__(self, layout: contract.ProfileFrameLayout) -> None:
        super().__init__()
        self.layout = _needs_goal(layout)

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        frames = observations.reshape(len(observations), -1, self.layout.frame_dim)
        return pursuit_action(profile_goal(self.layout, frames)[1])


class DwaPlannerProposer(Proposer):
    """A Nav2-like local planner (a DWA-style sampler), avoiding obstacles imperfectly.

    It simulates DWA_SAMPLES constant twists within the profile's accelerations for
    DWA_HORIZON_S, drops those that bring a circle of the profile's DWA_MISTUNING
    footprint share × the robot's circumscribed radius onto a scan return, and takes the
    best by DWA_WEIGHTS; with none left it turns in place towards the goal. It reads the
    scan of an older frame (DWA_MISTUNING's sensor delay), each sector as its nearest return
    spread over the sector's first, middle and last ray (the sectors hide where in them it
    is).
    """

    def __init__(self, layout: contract.ProfileFrameLayout) -> None:
        super().__init__()
        self.layout, self.profile = _needs_goal(layout), layout.profile
        self.directions = layout.sector_directions
        self.mount = layout.lidar_origin
        self.mistuning = DWA_MISTUNING.get(self.profile.name, DwaMistuning())
        if not 1 <= self.mistuning.sensor_delay_steps < layout.frame_stack:
            raise ValueError(f"sensor delay {self.mistuning.sensor_delay_steps} steps: the "
                             f"frame stack holds {layout.frame_stack} frames")
        self.radius = self.mistuning.footprint_share * self.profile.footprint.circumscribed_radius
        self.times = np.linspace(DWA_HORIZON_S / 10, DWA_HORIZON_S, 10)
        self.sides = np.zeros(0)
        """Per env: the side (+1 left, -1 right, 0 none yet) of the gap it steers for."""

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        frames = observations.reshape(len(observations), -1, self.layout.frame_dim)
        distance, bearing = profile_goal(self.layout, frames)
        sectors = self.layout.sectors
        with np.errstate(divide="ignore"):
            delayed = -np.log(frames[:, -1 - self.mistuning.sensor_delay_steps, :sectors])
        twist = frames[:, -1, sectors:sectors + 2] * (self.profile.max_linear_speed,
                                                        self.profile.max_angular_speed)
        starts = self.rows(len(observations), episode_start)
        if len(self.sides) != len(observations):
            self.sides = np.zeros(len(observations))
        self.sides[starts] = 0.0
        actions = [self._plan(row, delayed[row], twist[row], distance[row], bearing[row])
                   for row in range(len(observations))]
        return np.array(actions, dtype=np.float32)

    def _plan(self, row: int, ranges: np.ndarray, twist: np.ndarray, distance: float,
              bearing: float) -> tuple[float, float]:
        robot = self.profile
        seen = np.isfinite(ranges)
        points = (self.mount + ranges[seen, None, None] * self.directions[seen]).reshape(-1, 2)
        goal_distance = distance
        distance, bearing = self._waypoint(row, ranges, distance, bearing)
        # Slow down to arrive: no faster than reaches the goal in DWA_ARRIVAL_S.
        fastest = min(robot.max_linear_speed,
                      twist[0] + robot.max_linear_acceleration * DWA_WINDOW_S,
                      max(goal_distance / DWA_ARRIVAL_S, 0.05 * robot.max_linear_speed))
        slowest = min(max(0.0, twist[0] - robot.max_linear_acceleration * DWA_WINDOW_S), fastest)
        forward = np.linspace(slowest, fastest, DWA_SAMPLES[0])
        turn = np.linspace(max(-robot.max_angular_speed,
                               twist[1] - robot.max_angular_acceleration * DWA_WINDOW_S),
                           min(robot.max_angular_speed,
                               twist[1] + robot.max_angular_acceleration * DWA_WINDOW_S),
                           DWA_SAMPLES[1])
        v, w = (grid.reshape(-1, 1) for grid in np.meshgrid(forward, turn))
        # Standing still is no plan: it only ever scores by doing nothing wrong.
        moving = (v[:, 0] > 0.0) | (w[:, 0] != 0.0)
        v, w = v[moving], w[moving]
        t = self.times[None, :]
        heading = w * t
        straight = np.abs(w) < 1e-6
        safe_w = np.where(straight, 1.0, w)
        x = np.where(straight, v * t, v / safe_w * np.sin(heading))
        y = np.where(straight, 0.0, v / safe_w * (1.0 - np.cos(heading)))
        if len(points):
            gaps = np.hypot(x[..., None] - points[:, 0], y[..., None] - points[:, 1])
            clearance = gaps.min(axis=(1, 2)) - self.radius
        else:
            clearance = np.full(len(v), np.inf)
        goal_x, goal_y = distance * np.cos(bearing), distance * np.sin(bearing)
        # Progress: the closest the candidate comes to the goal (an arc through the goal
        # scores as arriving, not as the overshoot at its end).
        closest = np.hypot(goal_x - x, goal_y - y).min(axis=1)
        progress = (distance - closest) / (robot.max_linear_speed * DWA_HORIZON_S)
        end_bearing = np.arctan2(goal_y - y[:, -1], goal_x - x[:, -1]) - heading[:, -1]
        score = (DWA_WEIGHTS.progress * progress
                 + DWA_WEIGHTS.heading * np.cos(end_bearing)
                 + DWA_WEIGHTS.clearance * np.minimum(clearance, DWA_CLEARANCE_CAP)
                 / DWA_CLEARANCE_CAP
                 + DWA_WEIGHTS.speed * v[:, 0] / robot.max_linear_speed)
        score = np.where(clearance > 0.0, score, -np.inf)
        if not np.isfinite(score).any():
            return 0.0, float(np.sign(bearing) or 1.0)
        best = int(np.argmax(score))
        return (float(v[best, 0] / robot.max_linear_speed),
                float(w[best, 0] / robot.max_angular_speed))


    def _waypoint(self, row: int, ranges: np.ndarray, distance: float,
                  bearing: float) -> tuple[float, float]:
        """Where to head (distance, bearing): the goal when the sector towards it is open up
        to the goal, else the open sector (DWA_OPEN_RANGE clear) nearest the goal's bearing,
        DWA_OPEN_RANGE ahead, as a local planner steers for a gap (VFH-style). Once it has
        picked a side of the goal's bearing it keeps to it until the way to the goal opens,
        so it does not dither between two gaps."""
        centres = self.directions[:, 1]
        angles = np.arctan2(centres[:, 1], centres[:, 0])
        offsets = np.angle(np.exp(1j * (angles - bearing)))
        towards = int(np.argmin(np.abs(offsets)))
        if ranges[towards] > min(distance, DWA_OPEN_RANGE):
            self.sides[row] = 0.0
            return distance, bearing
        open_sectors = ranges > DWA_OPEN_RANGE
        if self.sides[row] and (open_sectors & (np.sign(offsets) == self.sides[row])).any():
            open_sectors &= np.sign(offsets) == self.sides[row]
        if not open_sectors.any():
            return distance, bearing
        best = np.flatnonzero(open_sectors)[np.argmin(np.abs(offsets[open_sectors]))]
        self.sides[row] = np.sign(offsets[best])
        return DWA_OPEN_RANGE, float(angles[best])


PROFILE_PROPOSERS: dict[str, Callable[[contract.ProfileFrameLayout, int], Proposer]] = {
    "follower": lambda layout, seed: FollowerProposer(layout),
    "planner": lambda layout, seed: DwaPlannerProposer(layout),
    "teleop": lambda layout, seed: TeleopProposer(layout.control_dt, seed),
    "arc": lambda layout, seed: ArcProposer(seed),
}
"""name -> factory(layout, seed) of every foreign proposer in a profile world: the naive
follower, the Nav2-like planner, the teleop-like walk and the arc."""


def proposers_for(layout: contract.TaskLayout) -> dict[str, Callable[..., Proposer]]:
    """The foreign proposers of a task's family (factory(layout, seed) by name)."""
    if isinstance(layout, contract.ProfileFrameLayout):
        return PROFILE_PROPOSERS
    return FOREIGN_PROPOSERS
