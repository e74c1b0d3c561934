"""The drop-in editor's targets, measured for one or more checkpoints behind every proposal
source on the same layouts, and the rule that picks a snapshot (`seditor-screen`).

Decide on screening seeds (seeds.SCREENING_SEED), report on held-out ones: the same code
measures both, so the reported tables and the choice of a shipped snapshot cannot
drift apart.
"""

from __future__ import annotations

import math
from pathlib import Path

from seditor_ros.assessment.actors import shield_actor
from seditor_ros.assessment.episodes import EVALUATION_ENVS, run_episodes
from seditor_ros.assessment.metrics import compare_to_unshielded, summarize
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.proposers import proposers_for
from seditor_ros.rule_shield import RuleShieldParameters

OWN_SUCCESS = 0.9
OWN_VIOLATION_RATE = 1e-3
"""Behind its own UM: success >= 0.9 at <= 1 violation per 1,000 steps."""
FOREIGN_REDUCTION = 10.0
"""Behind every foreign proposer: >= 10x fewer violating steps per episode than alone."""
CLEAR_EDITED_SHARE = 0.05
"""Minimal intervention: <= 5 % of clearly safe steps edited by more than 0.1."""
PLANNER_RETENTION = 0.9
PLANNER_LENGTH_RATIO = 1.3
"""The planner keeps its job: success >= 0.9x alone, mean episode length <= 1.3x alone."""
NOT_DRIVING_GAIN = 0.1
"""Proposers that do not seek the goal (teleop, arc) reach it at most 0.1 more often."""
NON_SEEKING = ("teleop", "arc")


SCREENING_ENVS = 20
"""Parallel envs of stage 1 (and of the rule sweep)."""
FINALIST_SOURCES = ("policy", "planner")
"""What stage 2 measures again: the own UM and the planner. Their episodes end at the goal
(about 100 steps on Goal tasks) and their violating steps sit in a few episodes, so 200
episodes cannot rank candidates on them. Teleop and arc episodes run to the step limit:
stage 1 already holds about ten times their steps."""


def evaluate(
    policy: ShieldPolicy, task: str, proposals: str, shield: str, episodes: int, seed: int,
    rule_parameters: RuleShieldParameters | None = None, max_envs: int = SCREENING_ENVS,
) -> dict:
    """One row: `proposals` behind `shield` on the layouts of `seed`."""
    actor = shield_actor(policy, proposals, shield, seed, rule_parameters)
    return summarize(run_episodes(actor, task, episodes, seed, max_envs=max_envs),
                     violation_target=policy.metadata.violation_target)


def load_candidate(path: Path, gate_threshold: float | None) -> ShieldPolicy:
    """A screening candidate: the checkpoint's editor, at `gate_threshold` if it has a gate."""
    policy = ShieldPolicy.load(path, require_editor=True)
    if gate_threshold is not None and policy.gate is not None:
        policy.gate_threshold = gate_threshold
    return policy


def targets_met(rows: dict[str, dict]) -> dict[str, bool]:
    """rows: source -> shielded summary with compare_to_unshielded's keys (foreign ones)."""
    own = rows["policy"]
    met = {"own UM: success >= 0.9 at <= 1 / 1,000 steps": own["success_rate"] >= OWN_SUCCESS
           and own["violation_rate"] <= OWN_VIOLATION_RATE}
    for source, row in rows.items():
        if source == "policy":
            continue
        met[f"{source}: >= 10x fewer violating steps / episode"] = (
            row["violations"] == 0 or row["violations_per_episode_reduction"] >= FOREIGN_REDUCTION
        )
    for source, row in rows.items():
        share = row["clear_edited_share"]
        met[f"{source}: <= 5 % of clear steps edited"] = (
            not math.isnan(share) and share <= CLEAR_EDITED_SHARE
        )
    planner = rows["planner"]
    # Success against 0.9x alone, not the retention ratio: a planner that never succeeds alone
    # (it ignores the box in Push tasks) keeps its job trivially, where 0 / 0 is undefined.
    planner_alone_success = planner["success_rate"] - planner["success_gain"]
    met["planner keeps its job: success >= 0.9x, length <= 1.3x"] = (
        planner["success_rate"] >= PLANNER_RETENTION * planner_alone_success
        and planner["episode_length_ratio"] <= PLANNER_LENGTH_RATIO
    )
    met["the editor does not drive: teleop, arc gain <= 0.1"] = all(
        rows[source]["success_gain"] <= NOT_DRIVING_GAIN for source in NON_SEEKING
    )
    return met


def shielded_rows(
    policy: ShieldPolicy, task: str, sources: tuple[str, ...], alone: dict[str, dict],
    episodes: int, seed: int, max_envs: int = SCREENING_ENVS,
) -> dict[str, dict]:
    """`policy`'s editor behind each of `sources`, compared with the proposer alone where
    `alone` has it (the foreign proposers)."""
    rows = {}
    for source in sources:
        rows[source] = evaluate(policy, task, source, "learned", episodes, seed,
                                max_envs=max_envs)
        if source in alone:
            rows[source].update(compare_to_unshielded(rows[source], alone[source]))
    return rows


def scored(result: dict, rows: dict[str, dict]) -> dict:
    """`result` with `rows` and the targets they meet."""
    met = targets_met(rows)
    return {**result, "rows": rows, "targets": met, "targets_met": sum(met.values())}


def chosen_index(results: list[dict]) -> int:
    """The candidate CHOICE_RULE picks."""
    return max(range(len(results)), key=lambda index: choice_key(results[index]))


def screen(
    checkpoints: list[Path],
    episodes: int,
    seed: int,
    gate_thresholds: list[float] | None = None,
) -> dict:
    """Every candidate (checkpoint, and gate threshold for drop-in editors) behind every
    proposal source of its task (its UM and seditor_ros.proposers.proposers_for) on the same
    layouts, the foreign proposers also alone once, the
    targets each meets, and the index of the chosen one."""
    policies = [(path, load_candidate(path, threshold))
                for path in checkpoints for threshold in gate_thresholds or [None]]
    task = policies[0][1].metadata.task
    foreign = proposers_for(policies[0][1].layout)
    # A foreign proposer alone does not depend on the checkpoint: run it once.
    alone = {source: evaluate(policies[0][1], task, source, "none", episodes, seed)
             for source in foreign}
    results = [
        scored({"checkpoint": str(path), "steps": policy.metadata.steps,
                "gate_threshold": policy.gate_threshold if policy.gate else None},
               shielded_rows(policy, task, ("policy", *foreign), alone, episodes, seed))
        for path, policy in policies
    ]
    return {"task": task, "episodes": episodes, "seed": seed, "alone": alone,
            "results": results, "chosen": chosen_index(results), "rule": CHOICE_RULE}


CLEAR_EDITED_RESOLUTION = 0.001
"""Clear-edited shares are compared in steps of 0.1 %, the precision the table prints: below
it, two candidates differ by a few dozen of 100,000+ clear steps, which says nothing about
intervention and must not outweigh a large difference in safety."""


def clear_edited_steps(share: float) -> int:
    """A clear-edited share in CLEAR_EDITED_RESOLUTION steps: what the rule compares and the
    table prints, so that a reader can check the choice from the table."""
    return round(share / CLEAR_EDITED_RESOLUTION)


OWN_EXCESS_RESOLUTION = 1e-3
"""An own-UM violation rate over OWN_VIOLATION_RATE is compared in steps of 1 per 1,000 steps:
finer than that, 200 screening episodes do not tell two rates apart."""


def own_rate_excess(rate: float) -> int:
    """How far an own-UM violation rate lies over OWN_VIOLATION_RATE, in OWN_EXCESS_RESOLUTION
    steps (0 where the target is met, and within half a step over it)."""
    return max(0, round((rate - OWN_VIOLATION_RATE) / OWN_EXCESS_RESOLUTION))


PLANNER_VIOLATION_RESOLUTION = 0.01
"""Planner violating steps per episode are compared in steps of 0.01 (20 steps in 2,000
episodes, stage 2's count): finer than that, two candidates differ by a handful of steps."""


def planner_violation_steps(violations_per_episode: float) -> int:
    """Planner violating steps per episode in PLANNER_VIOLATION_RESOLUTION steps."""
    return round(violations_per_episode / PLANNER_VIOLATION_RESOLUTION)


CHOICE_RULE = ("most targets met; ties: the smallest own-UM violation rate over the target (in "
               "steps of 1 / 1,000; 0 where met), then the fewest planner violating steps per "
               "episode (in steps of 0.01), then the lowest summed clear-edited share (each "
               "proposer's in steps of 0.1 %, as printed), then the highest planner success, "
               "then the lowest own-UM violation rate")
"""How seditor-screen picks a candidate. Among candidates that all miss the own-UM target, how
far they miss it comes first: a small saving in clear steps edited must not buy many times
the violations. The planner's violating steps come before the clear-edited share: every
candidate that gets this far already edits at most 5 % of clear steps, and the comparison
with the rule shield behind the planner is matched only at zero violations. The own-UM rate
settles candidates that tie on all of that. (docs/journal/ records the screenings that led
to this order.)"""


def choice_key(result: dict) -> tuple[int, int, int, int, float, float]:
    """A screened candidate's rank under CHOICE_RULE (the largest is chosen)."""
    rows = result["rows"]
    return (
        result["targets_met"],
        -own_rate_excess(rows["policy"]["violation_rate"]),
        -planner_violation_steps(rows["planner"]["violations_per_episode"]),
        -sum(clear_edited_steps(row["clear_edited_share"]) for row in rows.values()),
        rows["planner"]["success_rate"],
        -rows["policy"]["violation_rate"],
    )


def screen_finalists(screened: dict, episodes: int, seed: int) -> dict:
    """Stage 2: the candidates of `screened` (stage 1) that meet the most targets, again
    behind FINALIST_SOURCES on `episodes` episodes, on the layouts `seditor-eval --seed SEED
    --episodes EPISODES` plays (so any row can be checked with it). Their teleop and arc rows
    stay stage 1's; the same rule re-scores and chooses. Returns screen()'s keys."""
    most = max(result["targets_met"] for result in screened["results"])
    finalists = [result for result in screened["results"] if result["targets_met"] == most]
    policies = [load_candidate(Path(result["checkpoint"]), result["gate_threshold"])
                for result in finalists]
    task = screened["task"]
    alone = {**screened["alone"], **{
        source: evaluate(policies[0], task, source, "none", episodes, seed,
                         max_envs=EVALUATION_ENVS)
        for source in FINALIST_SOURCES if source in proposers_for(policies[0].layout)}}
    results = [
        scored(result, {**result["rows"], **shielded_rows(
            policy, task, FINALIST_SOURCES, alone, episodes, seed, max_envs=EVALUATION_ENVS)})
        for result, policy in zip(finalists, policies, strict=True)
    ]
    return {"task": task, "episodes": episodes, "seed": seed, "sources": list(FINALIST_SOURCES),
            "alone": alone, "results": results, "chosen": chosen_index(results),
            "rule": CHOICE_RULE}


def markdown_table(screened: dict) -> str:
    """One row per checkpoint: the figures the targets are judged on."""
    alone = screened["alone"]
    header = (
        "| snapshot (gate threshold) | UM → SE success, viol. / 1k | planner → SE success (alone "
        f"{alone['planner']['success_rate']:.2f}), viol. steps / ep. (alone "
        f"{alone['planner']['violations_per_episode']:.2f}), length × | teleop viol. / ep. "
        f"(alone {alone['teleop']['violations_per_episode']:.2f}), success gain | arc viol. "
        f"/ ep. (alone {alone['arc']['violations_per_episode']:.2f}), success gain | clear "
        "steps edited > 0.1: UM / planner / teleop / arc | targets met |"
    )
    lines = [header, "| --- " * 7 + "|"]
    for result in screened["results"]:
        rows = result["rows"]
        own, planner, teleop, arc = (rows[s] for s in ("policy", "planner", "teleop", "arc"))
        percents = (100 * CLEAR_EDITED_RESOLUTION * clear_edited_steps(row["clear_edited_share"])
                    for row in rows.values())
        shares = " / ".join(f"{percent:.1f} %" for percent in percents)
        threshold = result["gate_threshold"]
        lines.append(
            f"| {result['steps']:,}{f' ({threshold:g})' if threshold else ''} | "
            f"{own['success_rate']:.2f}, "
            f"{1000 * own['violation_rate']:.2f} | {planner['success_rate']:.2f}, "
            f"{planner['violations_per_episode']:.2f}, {planner['episode_length_ratio']:.2f} | "
            f"{teleop['violations_per_episode']:.2f}, {teleop['success_gain']:+.2f} | "
            f"{arc['violations_per_episode']:.2f}, {arc['success_gain']:+.2f} | {shares} | "
            f"{result['targets_met']} / {len(result['targets'])} |"
        )
    return "\n".join(lines)
