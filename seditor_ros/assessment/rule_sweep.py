"""The rule shield's sweep (`seditor-rule-sweep`): the collision_monitor-style shield over a
grid of settings behind the same proposers, on the same layouts as a learned editor, and
the frontier plot of both."""

from __future__ import annotations

import dataclasses
import itertools
from pathlib import Path

from seditor_ros.assessment.metrics import compare_to_unshielded
from seditor_ros.assessment.screening import evaluate
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.rule_shield import FootprintRuleParameters, RuleParameters, load_parameters

RULE_GRID = {
    "time_before_collision": (0.5, 1.0, 2.0),
    "zone_scale": (1.0, 1.5),
    "slowdown_ratio": (0.5, 1.0),
}
"""The rule shield's sweep: approach horizon (s), a factor on the stop and slowdown zones
(Safety Gym: their radii, the stop circle never inside the footprint; a robot profile: their
margins beyond the footprint), and the slowdown ratio (1.0: no slowdown)."""


def rule_settings(robot: str) -> list[tuple[dict, RuleParameters]]:
    """Every RULE_GRID point as (the grid values, the parameters), around the defaults."""
    defaults = load_parameters(robot)
    settings = []
    for horizon, scale, ratio in itertools.product(*RULE_GRID.values()):
        if isinstance(defaults, FootprintRuleParameters):
            zones = {"stop_margin": scale * defaults.stop_margin,
                     "slowdown_time": scale * defaults.slowdown_time}
        else:
            zones = {"stop_radius": max(defaults.footprint_radius, scale * defaults.stop_radius),
                     "slowdown_radius": scale * defaults.slowdown_radius}
        parameters = dataclasses.replace(
            defaults, time_before_collision=horizon, slowdown_ratio=ratio, **zones)
        grid = {"time_before_collision": horizon, "zone_scale": scale, "slowdown_ratio": ratio}
        settings.append((grid, parameters))
    return settings


def dominates(learned: dict, rule: dict) -> bool:
    """The learned shield Pareto-dominates a rule setting on the same layouts: at least its
    success at no more violating steps, or the same violating steps in shorter episodes."""
    no_more_violations = learned["violations"] <= rule["violations"]
    return no_more_violations and (
        learned["success_rate"] >= rule["success_rate"]
        or (learned["violations"] == rule["violations"]
            and learned["episode_length"] < rule["episode_length"])
    )


def sweep_rule_shield(
    checkpoint: Path, proposals: str, episodes: int, seed: int,
    gate_thresholds: list[float] | None = None,
) -> dict:
    """The rule shield at every RULE_GRID setting behind `proposals`, the learned shield of
    `checkpoint` (at its own gate threshold, and at each of `gate_thresholds`: the learned
    shield's own knob, tuned as fairly as the rule's) and no shield on the same layouts.
    The best rule setting: the highest success among those with >= 10x fewer violating
    steps per episode than no shield (ties: shorter episodes), else the fewest violations.
    Each learned row says whether it dominates every rule setting."""
    policy = ShieldPolicy.load(checkpoint, require_editor=True)
    task = policy.metadata.task
    if gate_thresholds and policy.gate is None:
        raise ValueError(f"{checkpoint} has no edit gate: gate thresholds do not apply")

    def run(shield: str, parameters: RuleParameters | None = None) -> dict:
        return evaluate(policy, task, proposals, shield, episodes, seed, parameters)

    alone = run("none")
    rules = []
    for grid, parameters in rule_settings(policy.layout.robot):
        row = run("rule", parameters)
        row.update(compare_to_unshielded(row, alone), grid=grid)
        rules.append(row)
    # The shipped threshold first; `policy` was loaded here, so setting it changes nothing else.
    thresholds = [policy.gate_threshold, *(gate_thresholds or [])] if policy.gate else [None]
    learned_rows = []
    for threshold in thresholds:
        if threshold is not None:
            policy.gate_threshold = threshold
        row = run("learned")
        row.update(compare_to_unshielded(row, alone), gate_threshold=threshold,
                   dominates_every_rule=all(dominates(row, rule) for rule in rules))
        learned_rows.append(row)

    def safe_enough(row: dict) -> bool:
        return row["violations"] == 0 or row["violations_per_episode_reduction"] >= 10.0

    candidates = [row for row in rules if safe_enough(row)]
    if candidates:
        best = max(candidates, key=lambda row: (row["success_rate"], -row["episode_length"]))
    else:
        best = min(rules, key=lambda row: row["violations_per_episode"])
    return {"task": task, "proposals": proposals, "episodes": episodes, "seed": seed,
            "checkpoint": str(checkpoint), "alone": alone, "learned": learned_rows[0],
            "learned_settings": learned_rows[1:], "rules": rules, "best_rule": best["grid"]}


def plot_frontier(sweeps: list[dict], out: Path) -> None:
    """Success against violating steps per episode: every rule setting, the learned shield
    and no shield, one panel per sweep (task and proposer)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axes = plt.subplots(1, len(sweeps), figsize=(5.5 * len(sweeps), 4.2), squeeze=False)
    for axis, sweep in zip(axes[0], sweeps, strict=True):
        rules = sweep["rules"]
        axis.scatter([r["violations_per_episode"] for r in rules],
                     [r["success_rate"] for r in rules], c="tab:gray", s=18,
                     label="rule shield (grid)")
        best = next(r for r in rules if r["grid"] == sweep["best_rule"])
        axis.scatter(best["violations_per_episode"], best["success_rate"], c="tab:orange",
                     s=60, marker="s", label="rule shield, best")
        settings = sweep["learned_settings"]
        if settings:
            axis.scatter([r["violations_per_episode"] for r in settings],
                         [r["success_rate"] for r in settings], c="tab:cyan", s=30, marker="^",
                         label="learned editor, other gate thresholds")
        for name, row, marker, colour in (("learned editor", sweep["learned"], "*", "tab:blue"),
                                          ("no shield", sweep["alone"], "x", "tab:red")):
            axis.scatter(row["violations_per_episode"], row["success_rate"], c=colour, s=120,
                         marker=marker, label=name)
        axis.set_xscale("symlog", linthresh=0.1)
        axis.set(xlabel="violating steps per episode ↓", ylabel="success rate ↑",
                 title=f"{sweep['task']}, {sweep['proposals']} proposes "
                       f"({sweep['episodes']} episodes)", ylim=(-0.02, 1.02))
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    plt.close(figure)
