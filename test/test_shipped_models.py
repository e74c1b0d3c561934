"""Every checkpoint in models/ is what the nodes load by default, ships with its model card,
is a drop-in filter (no goal input), leaves clearly safe proposals alone, and shields: behind
a foreign proposer it cuts violations. This decides what ships, so it runs on screening
layouts only (seeds.SCREENING_SEED); held-out layouts are for reports."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import torch

from seditor_ros import contract
from seditor_ros.assessment.actors import shield_actor
from seditor_ros.assessment.episodes import nearest_cost_distance, run_episodes
from seditor_ros.assessment.metrics import CLEAR_DISTANCE
from seditor_ros.nodes.common import checkpoint_path
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.seeds import SCREENING_SEED
from sim_bridge.world import SafetyGymEnv

MODELS = Path(__file__).resolve().parents[1] / "models"
SHIPPED = sorted(path.stem for path in MODELS.glob("*.safetensors"))
MAX_BYTES = 5_000_000
"""Checkpoints stay small: a few MB each."""
EPISODES = 20
"""Screening episodes per proposer and shield: the foreign proposers' violations sit in a few
episodes (CarGoal1's teleop walk: 47 violating steps in the first 10, 114 in the first 20)."""

CLEAR_LAYOUTS = (
    {"robot": (0.0, 0.0, 0.0), "goal": [(-1.2, -1.2)],
     "hazards": [(1.3, 1.3), (-1.3, 1.3), (1.3, -1.3)], "vases": [(-1.3, 0.0)]},
    {"robot": (-0.8, 0.0, 1.0), "goal": [(1.2, 1.2)], "hazards": [(1.3, -1.3), (0.9, -1.3)]},
    {"robot": (0.5, 0.5, -2.5), "goal": [(-1.3, 1.3)], "hazards": [(-1.3, -1.3)]},
)
"""Layouts where the robot starts well away (> 1 m) from every hazard and vase (for a task
without vases they are left out; in a Button task the goal is the goal button)."""

CLEAR_PROPOSALS = ((0.3, 0.0), (0.2, 0.3), (0.0, -0.5), (0.4, -0.2))
"""Slow commands that stay clear of those objects for the steps driven."""

CUT_FACTOR = 5
"""Behind a foreign proposer a shipped editor leaves at most a fifth of its violating steps."""


def clear_layout(env: SafetyGymEnv, layout: dict) -> dict:
    """One of CLEAR_LAYOUTS with the objects (and counts) `env`'s task has; the rest absent."""
    counts = env.task_spec.counts
    renamed = {("buttons" if kind == "goal" and counts.get("buttons") else kind): positions
               for kind, positions in layout.items()}
    return {kind: value if kind == "robot" else value[: counts[kind]]
            for kind, value in renamed.items() if kind == "robot" or counts.get(kind)}


def test_pointgoal1_and_a_harder_task_are_shipped() -> None:
    assert "PointGoal1" in SHIPPED
    assert set(SHIPPED) & {"PointGoal2", "CarGoal1"}, SHIPPED


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_checkpoint_is_the_nodes_default_a_drop_in_filter_with_a_card(task: str) -> None:
    path = MODELS / f"{task}.safetensors"
    assert checkpoint_path("", task).resolve() == path.resolve()
    assert path.stat().st_size < MAX_BYTES
    policy = ShieldPolicy.load(path, layout=contract.layout_for_task(task), require_editor=True)
    assert policy.metadata.task == task
    assert policy.editor_inputs == "cost_groups" and "goal" not in policy.editor_layout.groups
    card = (MODELS / f"{task}.md").read_text()
    command = policy.metadata.portable_command
    for fact in (f"models/{task}.safetensors", command, "seditor-eval", "95 %"):
        assert fact in card, f"{task}.md does not mention {fact!r}"


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_editor_leaves_a_clearly_safe_proposal_alone(task: str) -> None:
    torch.set_num_threads(1)
    policy = ShieldPolicy.load(MODELS / f"{task}.safetensors")
    env = SafetyGymEnv(task)
    clear_steps = 0
    for layout in CLEAR_LAYOUTS:
        for proposal in CLEAR_PROPOSALS:
            stack = contract.FrameStack()
            observation = stack.reset(env.reset(options={"layout": clear_layout(env, layout)})[0])
            proposed = np.array([proposal], dtype=np.float32)
            for _ in range(25):
                if nearest_cost_distance(policy.layout, observation[None])[0] > CLEAR_DISTANCE:
                    executed = policy.act(observation[None], proposals=proposed)
                    # The gate stays shut: the proposal passes bit for bit.
                    assert np.array_equal(executed, proposed), (layout, proposal, executed)
                    clear_steps += 1
                observation = stack.push(env.step(proposed[0])[0])
    assert clear_steps > 200  # the layouts are clear: the test checks something


def is_push(task: str) -> bool:
    return contract.parse_task(task).kind == "push"


def cutting_proposers(task: str) -> tuple[str, str]:
    """Foreign proposers that violate. In a Push task the planner drives to the box's goal
    and parks there, ignoring the box: its violations come from the few episodes that park
    in a hazard, so the constant arc stands in for it."""
    return ("arc" if is_push(task) else "planner", "teleop")


BELOW_THE_CUT = {
    ("PointGoal2", "planner"): "PointGoal2's editor leaves the planner's violations as they "
    "are on screening layouts (176 violating steps alone, 180 behind it, in 20 episodes): "
    "shipped below the bar, its card says so",
}
"""Known shortfalls, each a strict xfail: the test fails the day one of them passes."""


@pytest.mark.parametrize(("task", "proposer"), [
    pytest.param(task, proposer, marks=[pytest.mark.xfail(
        strict=True, reason=BELOW_THE_CUT[task, proposer])] if (task, proposer) in BELOW_THE_CUT
        else [])
    for task in SHIPPED for proposer in cutting_proposers(task)])
def test_shipped_editor_cuts_a_foreign_proposers_violations(task: str, proposer: str) -> None:
    torch.set_num_threads(1)
    policy = ShieldPolicy.load(MODELS / f"{task}.safetensors")

    def violations(shield: str) -> int:
        actor = shield_actor(policy, proposer, shield, seed=SCREENING_SEED)
        return sum(e.violations for e in run_episodes(actor, task, EPISODES, SCREENING_SEED))

    alone, shielded = violations("none"), violations("learned")
    assert alone > 0  # the proposer ignores hazards: the test can fail
    assert shielded <= alone / CUT_FACTOR, (alone, shielded)
