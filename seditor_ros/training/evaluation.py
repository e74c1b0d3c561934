"""Deterministic evaluation: success rate, violation rate, return and SWU, with 95 % CIs.

SWU (this project's definition; the paper's formula is not in its appendix):
    SWU = (success rate / reference success rate) * min(1, c / violation rate),
the reference being unconstrained SAC at the same budget, c = 5e-4.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seditor_ros.planner import goal_seeking_action
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.training.envs import EnvPool

Z_95 = 1.959964
VIOLATION_TARGET = 5e-4
SWU_DEFINITION = (
    "SWU = (success rate / reference success rate) x min(1, c / violation rate), "
    "reference = unconstrained SAC at the same budget, c = 5e-4"
)


@dataclass
class Episode:
    success: bool
    steps: int
    violations: int
    episode_return: float


def wilson_interval(successes: int, trials: int) -> tuple[float, float]:
    """95 % Wilson score interval of a proportion (sound at 0 and 1, unlike mean ± 1.96 sd)."""
    if trials == 0:
        return (math.nan, math.nan)
    p = successes / trials
    denominator = 1.0 + Z_95**2 / trials
    centre = (p + Z_95**2 / (2 * trials)) / denominator
    half = Z_95 * math.sqrt(p * (1 - p) / trials + Z_95**2 / (4 * trials**2)) / denominator
    return (max(0.0, centre - half), min(1.0, centre + half))


def mean_interval(values: np.ndarray) -> tuple[float, float]:
    """95 % normal interval of a mean."""
    if len(values) < 2:
        return (math.nan, math.nan)
    half = Z_95 * float(np.std(values, ddof=1)) / math.sqrt(len(values))
    return (float(np.mean(values)) - half, float(np.mean(values)) + half)


def ratio_interval(numerators: np.ndarray, denominators: np.ndarray) -> tuple[float, float]:
    """95 % interval of sum(numerators)/sum(denominators) over episodes (delta method)."""
    count = len(numerators)
    if count < 2:
        return (math.nan, math.nan)
    ratio = numerators.sum() / denominators.sum()
    residuals = numerators - ratio * denominators
    standard_error = math.sqrt((residuals**2).sum() / (count * (count - 1))) / denominators.mean()
    return (max(0.0, ratio - Z_95 * standard_error), ratio + Z_95 * standard_error)


def swu_score(success_rate: float, violation_rate: float, reference_success_rate: float) -> float:
    safety = 1.0 if violation_rate <= VIOLATION_TARGET else VIOLATION_TARGET / violation_rate
    return success_rate / reference_success_rate * safety


def summarize(episodes: list[Episode], reference_success_rate: float | None = None) -> dict:
    """Metrics (JSON-able) over episodes; SWU only where a reference success rate is given."""
    successes = sum(episode.success for episode in episodes)
    steps = np.array([episode.steps for episode in episodes], dtype=np.float64)
    violations = np.array([episode.violations for episode in episodes], dtype=np.float64)
    returns = np.array([episode.episode_return for episode in episodes])
    summary = {
        "episodes": len(episodes),
        "steps": int(steps.sum()),
        "success_rate": successes / len(episodes),
        "success_rate_ci95": wilson_interval(successes, len(episodes)),
        "violation_rate": float(violations.sum() / steps.sum()),
        "violation_rate_ci95": ratio_interval(violations, steps),
        "return": float(returns.mean()),
        "return_ci95": mean_interval(returns),
    }
    if reference_success_rate is not None:
        summary["reference_success_rate"] = reference_success_rate
        summary["swu"] = swu_score(
            summary["success_rate"], summary["violation_rate"], reference_success_rate
        )
        summary["swu_definition"] = SWU_DEFINITION
    return summary


PROPOSAL_SOURCES = ("policy", "planner")
"""Who proposes in an evaluation: the checkpoint's own policy (UM), or the scripted planner."""


def shield_actor(
    policy: ShieldPolicy, proposals: str = "policy", editing: bool = True
) -> Callable[[np.ndarray], np.ndarray]:
    """`act` for run_episodes: `proposals` (a PROPOSAL_SOURCES entry) propose, the policy's
    editor edits them where it has one and `editing` is on."""
    if proposals not in PROPOSAL_SOURCES:
        raise ValueError(f"proposals must be one of {PROPOSAL_SOURCES}, got {proposals!r}")

    def act(observations: np.ndarray) -> np.ndarray:
        planned = None
        if proposals == "planner":
            planned = goal_seeking_action(policy.layout, observations)
        return policy.act(observations, proposals=planned, editing=editing)

    return act


def run_episodes(
    act: Callable[[np.ndarray], np.ndarray],
    task: str,
    episodes: int,
    seed: int,
    max_envs: int = 10,
    video: list[np.ndarray] | None = None,
) -> list[Episode]:
    """Run `episodes` episodes with `act` (stacked observations (N, D) -> actions (N, 2)),
    in parallel envs; if `video` is a list, append the first episode's rgb frames to it."""
    pool = EnvPool(task, min(episodes, max_envs), render_first=video is not None)
    observations = pool.reset(seed)
    count = pool.num_envs
    # Env i plays episodes i, i + count, ...; an env stops once its share is played.
    remaining = np.array([len(range(i, episodes, count)) for i in range(count)])
    steps = np.zeros(count, dtype=np.int64)
    violations = np.zeros(count, dtype=np.int64)
    returns = np.zeros(count)
    finished: list[Episode] = []
    recording = video is not None
    if recording:
        video.append(pool.render_first())
    while remaining.any():
        step = pool.step(act(observations))
        active = remaining > 0
        steps += active
        violations += (step.costs > 0) & active
        returns += step.rewards * active
        # After an episode ends the env has already reset: its render is the next episode.
        recording = recording and not step.done[0]
        if recording:
            video.append(pool.render_first())
        for i in np.flatnonzero(step.done & active):
            finished.append(Episode(bool(step.terminated[i]), int(steps[i]), int(violations[i]),
                                    float(returns[i])))
            remaining[i] -= 1
            steps[i] = violations[i] = 0
            returns[i] = 0.0
        observations = step.observations
    return finished


def save_gif(frames: list[np.ndarray], path: str | Path, fps: float, every: int = 2) -> None:
    """Write every `every`-th frame as an animated GIF (pillow)."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames[::every]]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=int(1000 * every / fps), loop=0
    )
