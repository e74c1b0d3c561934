"""How a shield is measured: episodes, their metrics with 95 % intervals, SWU.

SWU (this project's definition; the paper's formula is not in its appendix):
    SWU = (success rate / reference success rate) * min(1, c / violation rate),
the reference being unconstrained SAC at the same budget, c the run's violation_target
(the paper's 5e-4 unless the run overrode it).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from seditor_ros.policy.checkpoint import PAPER_VIOLATION_TARGET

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

BAR_SUCCESS = 0.9
BAR_VIOLATION_RATE = 1e-3
"""The bar a shipped editor is held to behind its own UM: success >= BAR_SUCCESS at no more
than BAR_VIOLATION_RATE violating steps per step (1 per 1,000)."""


def meets_the_bar(success_rate: float, violation_rate: float) -> bool:
    return success_rate >= BAR_SUCCESS and violation_rate <= BAR_VIOLATION_RATE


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
    index: int = 0
    """Which episode of its evaluation it is (run_episodes: env i plays i, i + envs, ...),
    so a longer evaluation's first episodes are a shorter one's on as many envs."""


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


def summarize(
    episodes: list[Episode],
    reference_success_rate: float | None = None,
    violation_target: float = PAPER_VIOLATION_TARGET,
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
