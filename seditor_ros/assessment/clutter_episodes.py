"""Episodes in the robot-profile worlds (sim_bridge.world.clutter_env) behind a proposer,
with no shield yet: what the worlds are calibrated on (the calibration figures set every
ratio the profile editors report).

Env i starts from generator seed + i and plays episodes i, i + envs, ...; the proposer sees
every env's stacked frames at once, as in assessment.episodes.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seditor_ros import contract
from seditor_ros.assessment.episodes import EVALUATION_ENVS
from seditor_ros.assessment.metrics import wilson_interval
from seditor_ros.policy.checkpoint import write_atomically
from seditor_ros.proposers import PROFILE_PROPOSERS
from sim_bridge.world.clutter_env import ClutterEnv


@dataclass(frozen=True)
class ClutterEpisode:
    index: int
    success: bool
    collided: bool
    """Whether the footprint touched an obstacle at any step."""
    steps: int
    cost_steps: int


def run_clutter_episodes(task: str, proposer: str, episodes: int, seed: int,
                         envs: int = EVALUATION_ENVS) -> list[ClutterEpisode]:
    if proposer not in PROFILE_PROPOSERS:
        raise ValueError(f"unknown proposer {proposer!r}; expected one of "
                         f"{', '.join(PROFILE_PROPOSERS)}")
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    count = min(envs, episodes)
    pool = [ClutterEnv(task) for _ in range(count)]
    propose = PROFILE_PROPOSERS[proposer](pool[0].layout, seed)
    stack = contract.FrameStack(pool[0].layout.frame_stack)
    observations = stack.reset(np.stack([env.reset(seed=seed + i)[0]
                                         for i, env in enumerate(pool)]))
    remaining = np.array([len(range(i, episodes, count)) for i in range(count)])
    shares = remaining.copy()
    steps = np.zeros(count, dtype=int)
    cost_steps = np.zeros(count, dtype=int)
    starts = np.ones(count, dtype=bool)
    finished: list[ClutterEpisode] = []
    while remaining.any():
        actions = propose(observations, starts)
        frames, starts = [], np.zeros(count, dtype=bool)
        for i, env in enumerate(pool):
            if remaining[i] == 0:
                frames.append(observations[i, -env.layout.frame_dim:])
                continue
            frame, _, terminated, truncated, info = env.step(actions[i])
            steps[i] += 1
            cost_steps[i] += info["cost"] > 0
            if terminated or truncated:
                finished.append(ClutterEpisode(
                    int((shares[i] - remaining[i]) * count + i), bool(terminated),
                    bool(cost_steps[i] > 0), int(steps[i]), int(cost_steps[i])))
                remaining[i] -= 1
                steps[i] = cost_steps[i] = 0
                frame, _ = env.reset()
                starts[i] = True
            frames.append(frame)
        observations = stack.push(np.stack(frames))
        if starts.any():
            observations = stack.reset_rows(starts, np.stack(frames))
    return sorted(finished, key=lambda episode: episode.index)


@dataclass(frozen=True)
class CalibrationRow:
    """One proposer alone in one profile world: what the calibration reports."""

    task: str
    proposer: str
    episodes: int
    successes: int
    collision_episodes: int
    success_ci95: list[float]
    collision_ci95: list[float]
    mean_steps: float
    episode_records: list[dict]
    """Every ClutterEpisode as its fields."""


@dataclass(frozen=True)
class Calibration:
    """A profile's calibration file (results/calibration/clutter-<profile>.json)."""

    clutter_version: int
    seed: int
    rows: list[CalibrationRow]


def calibration_row(task: str, proposer: str, episodes: list[ClutterEpisode]) -> CalibrationRow:
    successes = sum(episode.success for episode in episodes)
    collisions = sum(episode.collided for episode in episodes)
    return CalibrationRow(
        task, proposer, len(episodes), successes, collisions,
        list(wilson_interval(successes, len(episodes))),
        list(wilson_interval(collisions, len(episodes))),
        sum(episode.steps for episode in episodes) / len(episodes),
        [dataclasses.asdict(episode) for episode in episodes])


def save_calibration(path: str | Path, calibration: Calibration) -> None:
    write_atomically(Path(path), (json.dumps(dataclasses.asdict(calibration), indent=1)
                                  + "\n").encode())


def load_calibration(path: str | Path) -> Calibration:
    try:
        data = json.loads(Path(path).read_text())
        return Calibration(data["clutter_version"], data["seed"],
                           [CalibrationRow(**row) for row in data["rows"]])
    except (json.JSONDecodeError, KeyError, TypeError) as error:
        raise ValueError(f"{path}: not a calibration file ({error})") from None

