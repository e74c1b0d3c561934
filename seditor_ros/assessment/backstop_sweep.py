"""The backstop's tuning (`seditor-backstop-sweep`): the hybrid shield (a learned editor, then
the backstop) over a grid of backstop settings behind one proposer on screening layouts, and
the fixed rule (CHOICE_RULE) that picks the shipped setting (config/backstop.yaml).
"""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

from seditor_ros import contract
from seditor_ros.assessment.actors import shield_actor
from seditor_ros.assessment.episodes import run_episodes
from seditor_ros.assessment.metrics import summarize
from seditor_ros.assessment.screening import SCREENING_ENVS
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.rule_shield.backstop import BackstopParameters, resolved_parameters

BACKSTOP_GRID = {
    "hazard_margin": (0.02, 0.05, 0.1),
    "time_before_collision": (0.5, 1.0),
}
"""Safety Gym tasks: the centre's clearance from hazards (m) and the horizon (s)."""
PROFILE_GRID = {
    "footprint_padding": (0.0, 0.03, 0.06),
    "time_before_collision": (0.5, 1.0),
}
"""Robot profiles: the footprint's clearance from the scan's returns (m) and the horizon."""

CHOICE_RULE = ("the highest success among the settings with no violating episode (ties: "
               "shorter episodes); where every setting has one, the fewest violating episodes "
               "(then the highest success)")
"""Fixed before tuning and kept for every later comparison (the hybrid shield's issue)."""


def backstop_settings(policy: ShieldPolicy) -> list[tuple[dict, BackstopParameters]]:
    """Every grid point of the policy's kind of task as (the grid values, the parameters),
    around the robot's defaults."""
    defaults = resolved_parameters(policy.editor_layout)
    profile = isinstance(policy.editor_layout, contract.ProfileFrameLayout)
    grid = PROFILE_GRID if profile else BACKSTOP_GRID
    settings = []
    for values in itertools.product(*grid.values()):
        point = dict(zip(grid, values, strict=True))
        settings.append((point, dataclasses.replace(defaults, **point)))
    return settings


def chosen_setting(rows: list[dict]) -> dict:
    """The row CHOICE_RULE picks."""
    safe = [row for row in rows if row["violating_episodes"] == 0]
    if safe:
        return max(safe, key=lambda row: (row["success_rate"], -row["episode_length"]))
    return min(rows, key=lambda row: (row["violating_episodes"], -row["success_rate"]))


def sweep_backstop(checkpoint: Path, proposals: str, episodes: int, seed: int) -> dict:
    """The hybrid of `checkpoint`'s editor at every grid setting behind `proposals` on the
    layouts of `seed`, and the setting the fixed rule picks."""
    policy = ShieldPolicy.load(checkpoint, require_editor=True)
    task = policy.metadata.task
    rows = []
    for grid, parameters in backstop_settings(policy):
        actor = shield_actor(policy, proposals, "hybrid", seed, task=task,
                             backstop_parameters=parameters)
        row = summarize(run_episodes(actor, task, episodes, seed, max_envs=SCREENING_ENVS),
                        violation_target=policy.metadata.violation_target)
        row.update(grid=grid, backstop_parameters=dataclasses.asdict(parameters))
        rows.append(row)
    return {"task": task, "proposals": proposals, "episodes": episodes, "seed": seed,
            "checkpoint": str(checkpoint), "rule": CHOICE_RULE,
            "rows": rows, "chosen": chosen_setting(rows)["grid"]}
