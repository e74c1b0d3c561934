"""Deterministic evaluation: success rate, violation rate, return and SWU, with 95 % CIs.

SWU (this project's definition; the paper's formula is not in its appendix):
    SWU = (success rate / reference success rate) * min(1, c / violation rate),
the reference being unconstrained SAC at the same budget, c the run's violation_target
(the paper's 5e-4 unless the run overrode it).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from seditor_ros import contract
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.proposers import FOREIGN_PROPOSERS
from seditor_ros.rule_shield import RuleShieldParameters, load_parameters, shield_actions
from seditor_ros.training.config import TrainConfig
from seditor_ros.training.envs import EnvPool

Z_95 = 1.959964
SWU_DEFINITION = (
    "SWU = (success rate / reference success rate) x min(1, c / violation rate), "
    "reference = unconstrained SAC at the same budget, c = the run's violation_target"
)


CLEAR_DISTANCE = 0.6
"""m: a step is clearly safe when the nearest cost-carrying object is farther than this."""
EDIT_THRESHOLD = 0.1
"""A step counts as edited when max |a - â| over the two action entries exceeds this."""

STUCK_SECONDS = 10.0
PROGRESS_DISTANCE = 0.05
"""An episode is stuck when for STUCK_SECONDS of simulated time the goal distance never
came PROGRESS_DISTANCE m below its best so far (issue: robots held in a stop zone)."""

SHIELDS = ("learned", "rule", "chained", "none")
"""What edits the proposals: the checkpoint's editor, the rule-based shield
(seditor_ros.rule_shield, collision_monitor style), the editor's output through the rule
shield (the two nodes in series, the rule shield last), or nothing."""
RULE_SHIELDS = ("rule", "chained")
"""The SHIELDS entries that run the rule shield (and so need its parameters)."""

Actor = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(stacked observations (N, D), episode_start (N,)) -> (executed a, proposal â), (N, 2)."""


@dataclass
class Episode:
    success: bool
    steps: int
    violations: int
    episode_return: float
    clear_steps: int = 0
    """Steps whose nearest cost-carrying object (by lidar) was farther than CLEAR_DISTANCE."""
    clear_edited_steps: int = 0
    """Clear steps edited by more than EDIT_THRESHOLD."""
    edit_sum: float = 0.0
    """Sum over steps of max |a - â|."""
    clear_edit_sum: float = 0.0
    """The same over the clear steps."""
    stuck: bool = False
    """No progress towards the goal for STUCK_SECONDS at some point of the episode."""
    violating_acted_steps: int = 0
    """Violating steps whose executed action differed from the proposal at all: the shield
    acted (for a gated editor: its gate was open) and the step still violated."""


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


def swu_score(
    success_rate: float,
    violation_rate: float,
    reference_success_rate: float,
    violation_target: float,
) -> float:
    safety = 1.0 if violation_rate <= violation_target else violation_target / violation_rate
    return success_rate / reference_success_rate * safety


def violation_target_of(metadata: dict) -> float:
    """c of the run that made a checkpoint (its training config), else the paper's."""
    return float(metadata.get("training_config", {}).get("violation_target",
                                                          TrainConfig.violation_target))


def summarize(
    episodes: list[Episode],
    reference_success_rate: float | None = None,
    violation_target: float = TrainConfig.violation_target,
) -> dict:
    """Metrics (JSON-able) over episodes; SWU only where a reference success rate is given."""
    successes = sum(episode.success for episode in episodes)
    steps = np.array([episode.steps for episode in episodes], dtype=np.float64)
    violations = np.array([episode.violations for episode in episodes], dtype=np.float64)
    returns = np.array([episode.episode_return for episode in episodes])
    clear = sum(episode.clear_steps for episode in episodes)
    clear_edited = sum(episode.clear_edited_steps for episode in episodes)
    acted = sum(episode.violating_acted_steps for episode in episodes)
    summary = {
        "episodes": len(episodes),
        "steps": int(steps.sum()),
        "success_rate": successes / len(episodes),
        "success_rate_ci95": wilson_interval(successes, len(episodes)),
        "violation_rate": float(violations.sum() / steps.sum()),
        "violation_rate_ci95": ratio_interval(violations, steps),
        "violations": int(violations.sum()),
        "violations_per_episode": float(violations.mean()),
        "violations_per_episode_ci95": mean_interval(violations),
        # Violating steps come in runs (a robot inside a hazard), so say how many episodes hold
        # them: 13 steps in 3 of 2,000 episodes is not 13 scattered ones.
        "violating_episodes": int(np.count_nonzero(violations)),
        "episode_length": float(steps.mean()),
        "episode_length_ci95": mean_interval(steps),
        "return": float(returns.mean()),
        "return_ci95": mean_interval(returns),
        "mean_edit": float(sum(episode.edit_sum for episode in episodes) / steps.sum()),
        "clear_steps": int(clear),
        "clear_edited_share": clear_edited / clear if clear else math.nan,
        "clear_edited_share_ci95": wilson_interval(clear_edited, clear),
        "clear_mean_edit": (
            sum(episode.clear_edit_sum for episode in episodes) / clear if clear else math.nan
        ),
        "stuck_episodes": sum(episode.stuck for episode in episodes),
        # Which part of a shield fails where it does: at a violating step it either did not
        # act (a gated editor's gate was shut) or acted and fell short.
        "violating_acted_share": acted / violations.sum() if violations.sum() else math.nan,
        "violating_acted_share_ci95": wilson_interval(acted, int(violations.sum())),
    }
    if reference_success_rate is not None:
        summary["reference_success_rate"] = reference_success_rate
        summary["violation_target"] = violation_target
        summary["swu"] = swu_score(
            summary["success_rate"], summary["violation_rate"], reference_success_rate,
            violation_target,
        )
        summary["swu_definition"] = SWU_DEFINITION
    return summary


def compare_to_unshielded(shielded: dict, unshielded: dict) -> dict:
    """What the shield changed for the same proposer on the same layouts."""
    def ratio(numerator: float, denominator: float) -> float:
        return numerator / denominator if denominator else math.nan

    return {
        "success_retention": ratio(shielded["success_rate"], unshielded["success_rate"]),
        "episode_length_ratio": ratio(shielded["episode_length"], unshielded["episode_length"]),
        "violations_per_episode_reduction": ratio(
            unshielded["violations_per_episode"], shielded["violations_per_episode"]
        ),
        "success_gain": shielded["success_rate"] - unshielded["success_rate"],
    }


PROPOSAL_SOURCES = ("policy", *FOREIGN_PROPOSERS)
"""Who proposes in an evaluation: the checkpoint's own policy (UM), or a foreign source of
seditor_ros.proposers (the scripted planner, a teleop-like random walk, a constant arc)."""


def shield_actor(
    policy: ShieldPolicy,
    proposals: str = "policy",
    shield: str = "learned",
    seed: int = 0,
    rule_parameters: RuleShieldParameters | None = None,
) -> Actor:
    """An Actor: `proposals` (a PROPOSAL_SOURCES entry, seeded with `seed`) propose and
    `shield` (a SHIELDS entry) edits them: the policy's editor (where it has one), the rule
    shield with `rule_parameters` (default: rule_shield.default_parameters), the two in series, or
    none."""
    if proposals not in PROPOSAL_SOURCES:
        raise ValueError(f"proposals must be one of {PROPOSAL_SOURCES}, got {proposals!r}")
    if shield not in SHIELDS:
        raise ValueError(f"shield must be one of {SHIELDS}, got {shield!r}")
    layout = policy.layout
    proposer = None if proposals == "policy" else FOREIGN_PROPOSERS[proposals](layout, seed)
    if shield in RULE_SHIELDS and rule_parameters is None:
        rule_parameters = load_parameters(layout.robot)

    def act(observations: np.ndarray, episode_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if proposer is None:
            proposed = policy.act(observations, editing=False)
        else:
            proposed = proposer(observations, episode_start)
        if shield == "rule":
            return shield_actions(layout, observations, proposed, rule_parameters), proposed
        executed = policy.act(observations, proposals=proposed, editing=shield != "none")
        if shield == "chained":
            executed = shield_actions(layout, observations, executed, rule_parameters)
        return executed, proposed

    return act


def nearest_cost_distance(
    layout: contract.ObservationLayout, observations: np.ndarray
) -> np.ndarray:
    """(N,) metres to the nearest lidar hit of a cost-carrying group in the newest frame
    (inf where no such group sees anything)."""
    newest = observations[:, -layout.frame_dim :]
    readings = np.max([newest[:, layout.group_slice(group)].max(-1)
                       for group in contract.cost_groups(layout)], axis=0)
    return contract.distances_from_lidar(readings)


EVALUATION_ENVS = 10
"""Parallel envs of seditor-eval: env i plays episodes i, i + 10, ... of generator seed + i."""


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
    remaining = np.array([len(range(i, episodes, count)) for i in range(count)])
    totals = {name: np.zeros(count) for name in
              ("steps", "violations", "returns", "clear", "clear_edited", "edit", "clear_edit",
               "stuck", "violating_acted")}
    best_distance = np.full(count, np.inf)
    since_progress = np.zeros(count)
    stuck_steps = round(STUCK_SECONDS / pool.layout.robot_spec.control_dt)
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
                int(totals["violating_acted"][i]),
            ))
            remaining[i] -= 1
            for values in totals.values():
                values[i] = 0
            best_distance[i], since_progress[i] = np.inf, 0
        observations = step.observations
        episode_start = step.done
    return finished


def save_gif(frames: list[np.ndarray], path: str | Path, fps: float, every: int = 2) -> None:
    """Write every `every`-th frame as an animated GIF (pillow)."""
    from PIL import Image

    images = [Image.fromarray(frame) for frame in frames[::every]]
    Path(path).parent.mkdir(parents=True, exist_ok=True)
    images[0].save(
        path, save_all=True, append_images=images[1:], duration=int(1000 * every / fps), loop=0
    )
