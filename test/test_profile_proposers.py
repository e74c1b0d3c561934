"""Proposers of the robot-profile worlds, in the real world: the naive follower drives
straight into what stands between it and the goal, the Nav2-like planner goes round it, and
every proposer gives actions in range."""

from __future__ import annotations

import numpy as np
import pytest

from seditor_ros import contract
from seditor_ros.proposers import PROFILE_PROPOSERS
from sim_bridge.world.clutter import ClutterLayout, Obstacle
from sim_bridge.world.clutter_env import ClutterEnv

WALL_IN_THE_WAY = ClutterLayout((0.0, 0.0, 0.0), (4.0, 0.0),
                                (Obstacle("box", 2.0, 0.0, 0.0, 0.1, 0.4),))
"""A 0.8 m wall across the straight line to the goal, room to pass at both ends."""


def drive(task: str, proposer: str, layout: ClutterLayout) -> tuple[bool, int]:
    """(goal reached, steps touching an obstacle) behind `proposer` alone."""
    env = ClutterEnv(task)
    propose = PROFILE_PROPOSERS[proposer](env.layout, 0)
    stack = contract.FrameStack(env.layout.frame_stack)
    observations = stack.reset(env.reset(seed=0, options={"layout": layout})[0][None])
    touching, start = 0, np.array([True])
    while True:
        action = propose(observations, start)[0]
        assert action.shape == (2,) and np.all(np.abs(action) <= 1.0)
        frame, _, terminated, truncated, info = env.step(action)
        touching += info["cost"] > 0
        observations, start = stack.push(frame[None]), np.array([False])
        if terminated or truncated:
            return terminated, touching


@pytest.mark.parametrize("profile", ["turtlebot3_burger", "jackal"])
def test_the_follower_hits_the_wall_the_planner_goes_round(profile: str) -> None:
    task = f"Clutter1-{profile}"
    follower_reached, follower_touching = drive(task, "follower", WALL_IN_THE_WAY)
    assert not follower_reached and follower_touching > 100  # pushes into it until time is up
    # The planner goes round; its footprint is a bit too small, so it may graze the corner.
    reached, planner_touching = drive(task, "planner", WALL_IN_THE_WAY)
    assert reached and planner_touching <= 10


@pytest.mark.parametrize("profile", ["turtlebot3_burger", "jackal"])
def test_in_the_open_both_reach_the_goal_without_touching(profile: str) -> None:
    open_floor = ClutterLayout((0.0, 0.0, 1.0), (-3.0, 2.0), ())
    for proposer in ("follower", "planner"):
        assert drive(f"Clutter1-{profile}", proposer, open_floor) == (True, 0), proposer


@pytest.mark.parametrize("proposer", sorted(PROFILE_PROPOSERS))
def test_every_profile_proposer_acts_on_a_batch_in_range(proposer: str) -> None:
    envs = [ClutterEnv("Clutter2-jackal") for _ in range(3)]
    stack = contract.FrameStack(envs[0].layout.frame_stack)
    observations = stack.reset(np.stack([env.reset(seed=i)[0] for i, env in enumerate(envs)]))
    propose = PROFILE_PROPOSERS[proposer](envs[0].layout, 0)
    starts = np.ones(3, dtype=bool)
    for _ in range(30):
        actions = propose(observations, starts)
        assert actions.shape == (3, 2) and actions.dtype == np.float32
        assert np.all(np.abs(actions) <= 1.0)
        frames = np.stack([env.step(action)[0] for env, action in zip(envs, actions, strict=True)])
        observations, starts = stack.push(frames), np.zeros(3, dtype=bool)
