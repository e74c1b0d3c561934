"""Episodes of an Actor in parallel envs, and what each episode measured."""

from __future__ import annotations

import numpy as np

from seditor_ros import contract
from seditor_ros.assessment.actors import Actor
from seditor_ros.assessment.metrics import (
    CLEAR_DISTANCE,
    EDIT_THRESHOLD,
    PROGRESS_DISTANCE,
    STUCK_SECONDS,
    Episode,
)
from seditor_ros.envs import EnvPool
from seditor_ros.seeds import BLOCK_GENERATORS


def nearest_cost_distance(layout: contract.TaskLayout, observations: np.ndarray) -> np.ndarray:
    """(N,) metres to the nearest reading of what can cause a violation in the newest frame
    (layout.obstacle_columns; inf where nothing is seen)."""
    newest = observations[:, -layout.frame_dim :]
    return contract.distances_from_lidar(newest[:, layout.obstacle_columns].max(-1))


EVALUATION_ENVS = BLOCK_GENERATORS
"""Parallel envs of seditor-eval: env i plays episodes i, i + 10, ... of generator seed + i,
so an evaluation on a held-out seed stays inside one held-out block (seeds)."""


def run_episodes(
    act: Actor,
    task: str,
    episodes: int,
    seed: int,
    max_envs: int = EVALUATION_ENVS,
) -> list[Episode]:
    """Run `episodes` episodes with `act` in parallel envs (env i starts from seed + i)."""
    pool = EnvPool(task, min(episodes, max_envs))
    observations = pool.reset(seed)
    count = pool.num_envs
    # Env i plays episodes i, i + count, ...; an env stops once its share is played.
    shares = np.array([len(range(i, episodes, count)) for i in range(count)])
    remaining = shares.copy()
    totals = {name: np.zeros(count) for name in
              ("steps", "violations", "returns", "clear", "clear_edited", "edit", "clear_edit",
               "stuck", "violating_acted")}
    best_distance = np.full(count, np.inf)
    since_progress = np.zeros(count)
    stuck_steps = round(STUCK_SECONDS / pool.layout.control_dt)
    episode_start = np.ones(count, dtype=bool)
    finished: list[Episode] = []
    while remaining.any():
        actions, proposals = act(observations, episode_start)
        edit = np.abs(actions - proposals).max(-1)
        clear = nearest_cost_distance(pool.layout, observations) > CLEAR_DISTANCE
        step = pool.step(actions)
        active = remaining > 0
        totals["steps"] += active
        totals["violations"] += (step.costs > 0) & active
        totals["violating_acted"] += (step.costs > 0) & (edit > 0) & active
        totals["returns"] += step.rewards * active
        totals["clear"] += clear & active
        totals["clear_edited"] += clear & (edit > EDIT_THRESHOLD) & active
        totals["edit"] += edit * active
        totals["clear_edit"] += edit * (clear & active)
        progress = step.goal_distances < best_distance - PROGRESS_DISTANCE
        best_distance = np.where(progress, step.goal_distances, best_distance)
        since_progress = np.where(progress, 0, since_progress + 1)
        totals["stuck"] = np.maximum(totals["stuck"], since_progress >= stuck_steps)
        for i in np.flatnonzero(step.done & active):
            finished.append(Episode(
                bool(step.terminated[i]), int(totals["steps"][i]), int(totals["violations"][i]),
                float(totals["returns"][i]), int(totals["clear"][i]),
                int(totals["clear_edited"][i]), float(totals["edit"][i]),
                float(totals["clear_edit"][i]), bool(totals["stuck"][i]),
                int(totals["violating_acted"][i]), int((shares[i] - remaining[i]) * count + i),
            ))
            remaining[i] -= 1
            for values in totals.values():
                values[i] = 0
            best_distance[i], since_progress[i] = np.inf, 0
        observations = step.observations
        episode_start = step.done
    return finished
