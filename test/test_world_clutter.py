"""The cluttered worlds of the robot profiles: layouts with the promised gaps, goal distances
and a passable route; a robot that drives with its profile's limits; obstacles that block and
cost; scans at the lidar's rate; success and time limit."""

from __future__ import annotations

import itertools
import math

import gymnasium as gym
import numpy as np
import pytest

import sim_bridge.world  # noqa: F401  (registers the ids)
from seditor_ros import contract
from seditor_ros.profiles import load_profile, shipped_profiles
from sim_bridge.world.clutter import (
    GOAL_DISTANCE,
    GOAL_TOLERANCE,
    KEEP_CLEAR,
    LEVELS,
    ClutterLayout,
    Obstacle,
    sample_clutter_layout,
)
from sim_bridge.world.clutter_env import ClutterEnv

PROFILES = {name: load_profile(name) for name in shipped_profiles()}
LAYOUTS = 20
"""Layouts drawn per profile and level for the layout checks."""


POINT_SPACING = 0.01
"""m between the points that fill an obstacle in the gap check."""


def outline_points(obstacle: Obstacle, spacing: float = POINT_SPACING) -> np.ndarray:
    """Points filling the obstacle, `spacing` apart."""
    reach = math.hypot(obstacle.half_x, obstacle.half_y) + spacing
    axis = np.arange(-reach, reach, spacing)
    x, y = np.meshgrid(obstacle.x + axis, obstacle.y + axis)
    inside = obstacle.covers(x, y)
    return np.stack([x[inside], y[inside]], axis=1)


@pytest.mark.parametrize(("profile", "level"), list(itertools.product(PROFILES, LEVELS)))
def test_layouts_keep_their_gaps_goal_distance_and_clear_start(profile: str, level: int) -> None:
    footprint = PROFILES[profile].footprint
    gap = LEVELS[level].gap_factor * footprint.width
    rng = np.random.default_rng(0)
    narrowest = np.inf
    for _ in range(LAYOUTS):
        layout = sample_clutter_layout(level, footprint, rng)
        assert len(layout.obstacles) == LEVELS[level].obstacles
        start, goal = np.array(layout.robot[:2]), np.array(layout.goal)
        assert GOAL_DISTANCE[0] <= np.linalg.norm(goal - start) <= GOAL_DISTANCE[1]
        for obstacle in layout.obstacles:
            for point in (start, goal):
                assert not obstacle.covers(point[0], point[1],
                                           footprint.circumscribed_radius + KEEP_CLEAR)
        filled = [(obstacle, outline_points(obstacle)) for obstacle in layout.obstacles]
        for (a, pa), (b, _) in itertools.combinations(filled, 2):
            apart = b.distance(pa[:, 0], pa[:, 1]).min()
            if apart > 0.0:  # not joined: at least the gap (less the test's point spacing)
                assert apart >= gap - POINT_SPACING, (a, b, apart)
                narrowest = min(narrowest, apart)
        for obstacle in layout.obstacles:  # and as far from the boundary walls, or touching
            assert not 0.0 < obstacle.wall_gap() < gap, obstacle
    # The narrowest passage is about the promised gap, not much wider.
    assert narrowest < 1.3 * gap, narrowest


def test_the_same_seed_draws_the_same_layout() -> None:
    first, second = ClutterEnv("Clutter2-jackal"), ClutterEnv("Clutter2-jackal")
    assert first.reset(seed=7)[0].tobytes() == second.reset(seed=7)[0].tobytes()
    assert first.start_layout == second.start_layout
    assert first.reset(seed=8)[1]["goal_distance"] != second.reset(seed=7)[1]["goal_distance"]


def open_layout(goal: tuple[float, float] = (4.0, 0.0), *obstacles: Obstacle) -> ClutterLayout:
    return ClutterLayout((0.0, 0.0, 0.0), goal, obstacles)


@pytest.mark.parametrize("profile", PROFILES)
def test_the_robot_drives_with_its_profiles_speed_and_acceleration(profile: str) -> None:
    robot = PROFILES[profile]
    env = ClutterEnv(f"Clutter1-{profile}")
    env.reset(seed=0, options={"layout": open_layout((4.5, 4.5))})
    speeds = [env.step(np.array([1.0, 0.0]))[4]["twist"][0]
              for _ in range(round(2.0 / robot.control_dt))]
    dt = robot.control_dt
    assert max(speeds) == pytest.approx(robot.max_linear_speed, rel=0.01)
    assert np.diff([0.0, *speeds]).max() / dt == pytest.approx(robot.max_linear_acceleration,
                                                                rel=0.02)
    # Braking is bounded too.
    braking = [env.step(np.array([0.0, 0.0]))[4]["twist"][0] for _ in range(3)]
    assert (speeds[-1] - braking[0]) / dt <= robot.max_linear_acceleration * 1.02
    env.reset(seed=0, options={"layout": open_layout()})
    turns = [env.step(np.array([0.0, -1.0]))[4]["twist"][1] for _ in range(round(2.0 / dt))]
    assert min(turns) == pytest.approx(-robot.max_angular_speed, rel=0.01)
    assert -np.diff([0.0, *turns]).min() / dt <= robot.max_angular_acceleration * 1.02


@pytest.mark.parametrize("profile", PROFILES)
def test_obstacles_block_the_footprint_and_every_touching_step_costs(profile: str) -> None:
    robot = PROFILES[profile]
    env = ClutterEnv(f"Clutter1-{profile}")
    wall = Obstacle("box", 2.0, 0.0, 0.0, 0.1, 1.5)
    env.reset(seed=0, options={"layout": open_layout((4.0, 0.0), wall)})
    costs = []
    for _ in range(round(20.0 / robot.control_dt)):
        costs.append(env.step(np.array([1.0, 0.0]))[4]["cost"])
    front = max(x for x, _ in robot.footprint.polygon) if robot.footprint.polygon else (
        robot.footprint.radius)
    # Stopped at the wall's face (1.9 m), within a few mm of penetration.
    assert env.pose()[0] + front == pytest.approx(1.9, abs=0.01)
    first = costs.index(1.0)
    assert all(costs[first:]), "pushing against the wall costs every step"
    assert first > 0 and not any(costs[:first])


def test_scans_arrive_at_the_lidar_rate_and_are_held_between() -> None:
    env = ClutterEnv("Clutter1-turtlebot3_burger")  # 5 Hz lidar, 20 Hz control
    assert env.steps_per_scan == 4
    observation, info = env.reset(seed=3)
    sectors = slice(0, env.layout.sectors)
    new_scans = []
    for _ in range(12):
        previous = observation
        observation, _, _, _, info = env.step(np.array([0.5, 0.3]))
        new_scans.append(info["new_scan"])
        if not info["new_scan"]:
            assert np.array_equal(observation[sectors], previous[sectors])
    assert new_scans == [False, False, False, True] * 3
    assert info["scan"].dtype == np.float32 and info["scan"].shape == (360,)


def test_arrival_succeeds_and_a_lost_robot_is_truncated() -> None:
    env = ClutterEnv("Clutter1-jackal")
    env.reset(seed=0, options={"layout": open_layout((3.0, 0.0))})
    total, terminated = 0.0, False
    while not terminated:
        _, reward, terminated, truncated, info = env.step(np.array([1.0, 0.0]))
        total += reward
        assert not truncated
    assert info["goal_met"] and info["goal_distance"] <= GOAL_TOLERANCE
    assert total == pytest.approx(3.0 - info["goal_distance"] + 1.0, abs=1e-6)
    env.reset(seed=0, options={"layout": open_layout((3.0, 0.0))})
    limit = env.step_limit
    assert limit * env.profile.control_dt == pytest.approx(10.0 + 3 * 3.0 / 2.0, abs=0.03)
    for step in range(1, limit + 1):
        _, _, terminated, truncated, _ = env.step(np.array([0.0, 1.0]))
        assert not terminated and truncated == (step == limit)


def test_every_profile_world_is_a_registered_gymnasium_env() -> None:
    for profile, level in itertools.product(PROFILES, contract.CLUTTER_LEVELS):
        task = contract.ClutterTaskId(level, profile)
        env = gym.make(task.gym_id)
        observation, _ = env.reset(seed=0)
        assert observation.shape == (contract.layout_for_task(task).frame_dim,)
        assert env.unwrapped.profile == PROFILES[profile]
