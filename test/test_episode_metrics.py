"""What run_episodes measures on scripted actors: an episode is stuck exactly when the robot
makes no progress towards the goal for STUCK_SECONDS, and episodes carry their index."""

from __future__ import annotations

import numpy as np

from seditor_ros import contract
from seditor_ros.assessment.episodes import run_episodes
from seditor_ros.assessment.metrics import STUCK_SECONDS, summarize
from seditor_ros.planner import goal_seeking_action

TASK = "PointGoal1"
LAYOUT = contract.layout_for_task(TASK)
STALL_START = 10
"""The planner drives for 10 steps (0.2 s) before a scripted stall."""


def stalling_planner(stall_steps: int):
    """The scripted planner, standing still (zero command) from STALL_START for
    `stall_steps` steps of each episode, then driving on."""
    steps: np.ndarray | None = None

    def act(observations: np.ndarray, episode_start: np.ndarray):
        nonlocal steps
        steps = np.zeros(len(observations), int) if steps is None else steps
        steps[episode_start] = 0
        actions = goal_seeking_action(LAYOUT, observations)
        stalled = (steps >= STALL_START) & (steps < STALL_START + stall_steps)
        actions[stalled] = 0.0
        steps += 1
        return actions, actions

    return act


def test_an_episode_is_stuck_exactly_when_it_stalls_for_the_stuck_time() -> None:
    stuck_steps = round(STUCK_SECONDS / LAYOUT.robot_spec.control_dt)
    # Short of the stuck time by 60 steps (1.2 s): the few steps of slow progress around
    # the stall (accelerating, braking) stay below it.
    short, long = stuck_steps - 60, stuck_steps
    runs = {stall: run_episodes(stalling_planner(stall), TASK, 4, seed=11)
            for stall in (0, short, long)}
    # The planner alone reaches these goals without stalling.
    assert all(episode.success and not episode.stuck for episode in runs[0])
    assert not any(episode.stuck for episode in runs[short])
    assert all(episode.stuck for episode in runs[long])
    assert summarize(runs[long])["stuck_episodes"] == 4
    # A stall only delays the goal: by as many steps, give or take one.
    for stall in (short, long):
        for alone, stalled in zip(runs[0], runs[stall], strict=True):
            assert stalled.success and abs(stalled.steps - alone.steps - stall) <= 1


def test_episodes_carry_their_index_in_the_evaluation() -> None:
    episodes = run_episodes(stalling_planner(0), TASK, 13, seed=11, max_envs=5)
    assert sorted(episode.index for episode in episodes) == list(range(13))
