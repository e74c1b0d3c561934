"""Who proposes and what edits, as one Actor: the checkpoint's own UM or a foreign proposal
source, behind the learned editor, the rule shield, the two in series, or nothing."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from seditor_ros.assessment.lidar_noise import LidarNoise, NoisyShieldInput
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.proposers import FOREIGN_PROPOSERS, PROFILE_PROPOSERS, proposers_for
from seditor_ros.rule_shield import RuleParameters, load_parameters, shield_actions
from seditor_ros.rule_shield.backstop import Backstop, BackstopParameters

SHIELDS = ("learned", "rule", "backstop", "chained", "hybrid", "none")
"""What edits the proposals: the checkpoint's editor, the rule-based shield
(seditor_ros.rule_shield, collision_monitor style), the escape-aware backstop alone
(rule_shield.backstop: an approach-only rule), the editor's output through the rule shield
(the two nodes in series, the rule shield last), the editor then the backstop in one step
(the hybrid), or nothing."""
NEEDS_NO_EDITOR = ("rule", "backstop", "none")
"""The SHIELDS entries that run without the checkpoint's editor."""
RULE_SHIELDS = ("rule", "chained")
"""The SHIELDS entries that run the rule shield (and so need its parameters)."""

Actor = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, np.ndarray]]
"""(stacked observations (N, D), episode_start (N,)) -> (executed a, proposal â), (N, 2)."""


PROPOSAL_SOURCES = ("policy", *dict.fromkeys([*FOREIGN_PROPOSERS, *PROFILE_PROPOSERS]))
"""Who proposes in an evaluation: the checkpoint's own policy (UM), or a foreign source of
seditor_ros.proposers (the scripted planner, a teleop-like random walk, a constant arc; in a
robot-profile world the planner is the Nav2-like one, and the naive follower joins them)."""


def shield_actor(
    policy: ShieldPolicy,
    proposals: str = "policy",
    shield: str = "learned",
    seed: int = 0,
    rule_parameters: RuleParameters | None = None,
    task: str | None = None,
    backstop_parameters: BackstopParameters | None = None,
    shield_noise: LidarNoise | None = None,
) -> Actor:
    """An Actor in `task` (default: the checkpoint's): `proposals` (a PROPOSAL_SOURCES
    entry, seeded with `seed`) propose and `shield` (a SHIELDS entry) edits them: the
    policy's editor (where it has one), the rule shield with `rule_parameters` (default:
    rule_shield.default_parameters), the two in series, the editor then the backstop with
    `backstop_parameters` (default: config/backstop.yaml's), or none. With `shield_noise`
    the shield reads a noisy lidar (seeded with `seed`), the proposer the clean one."""
    if proposals not in PROPOSAL_SOURCES:
        raise ValueError(f"proposals must be one of {PROPOSAL_SOURCES}, got {proposals!r}")
    if shield not in SHIELDS:
        raise ValueError(f"shield must be one of {SHIELDS}, got {shield!r}")
    layout = policy.layout
    foreign = proposers_for(layout)
    if proposals != "policy" and proposals not in foreign:
        raise ValueError(f"proposals {proposals!r} are not a source of {layout.robot}'s tasks "
                         f"(policy, {', '.join(foreign)})")
    proposer = None if proposals == "policy" else foreign[proposals](layout, seed)
    if shield in RULE_SHIELDS and rule_parameters is None:
        rule_parameters = load_parameters(layout.robot)
    backstop = None
    if shield in ("backstop", "hybrid"):
        backstop = Backstop.for_task(task or policy.metadata.task, layout, backstop_parameters)

    noisy = None if shield_noise is None else NoisyShieldInput(layout, shield_noise, seed)

    def act(clean: np.ndarray, episode_start: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        if proposer is None:
            proposed = policy.act(clean, editing=False)
        else:
            proposed = proposer(clean, episode_start)
        observations = clean if noisy is None else noisy(clean, episode_start)
        if shield == "rule":
            return shield_actions(layout, observations, proposed, rule_parameters), proposed
        if shield == "backstop":
            return backstop(observations, proposed), proposed
        if shield == "hybrid":
            edited = policy.act(observations, proposals=proposed)
            return backstop(observations, edited), proposed
        executed = policy.act(observations, proposals=proposed, editing=shield != "none")
        if shield == "chained":
            executed = shield_actions(layout, observations, executed, rule_parameters)
        return executed, proposed

    return act
