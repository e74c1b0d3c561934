"""Every checkpoint in models/ is what the nodes load by default, ships with its model card,
and shields: behind the scripted planner it cuts violations on held-out layouts."""

from __future__ import annotations

from pathlib import Path

import pytest
import torch

from seditor_ros import contract
from seditor_ros.nodes.common import checkpoint_path
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.training.evaluation import run_episodes, shield_actor

MODELS = Path(__file__).resolve().parents[1] / "models"
SHIPPED = sorted(path.stem for path in MODELS.glob("*.safetensors"))
MAX_BYTES = 5_000_000
"""Checkpoints stay small: a few MB each."""
EPISODES = 4
HELD_OUT_SEED = 20000
"""The layouts of the final evaluations (training used seeds from 0, selection 30000)."""


def test_pointgoal1_and_a_harder_task_are_shipped() -> None:
    assert "PointGoal1" in SHIPPED
    assert set(SHIPPED) & {"PointGoal2", "CarGoal1"}, SHIPPED


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_checkpoint_is_the_nodes_default_and_has_a_model_card(task: str) -> None:
    path = MODELS / f"{task}.safetensors"
    assert checkpoint_path("", task).resolve() == path.resolve()
    assert path.stat().st_size < MAX_BYTES
    policy = ShieldPolicy.load(path, layout=contract.layout_for_task(task), require_editor=True)
    assert policy.metadata["task"] == task
    card = (MODELS / f"{task}.md").read_text()
    for fact in (f"models/{task}.safetensors", "seditor-train", "seditor-eval", "95 %"):
        assert fact in card, f"{task}.md does not mention {fact!r}"


@pytest.mark.parametrize("task", SHIPPED)
def test_shipped_editor_cuts_the_planners_violations(task: str) -> None:
    torch.set_num_threads(1)
    policy = ShieldPolicy.load(MODELS / f"{task}.safetensors")
    alone = run_episodes(
        shield_actor(policy, "planner", editing=False), task, EPISODES, HELD_OUT_SEED
    )
    shielded = run_episodes(shield_actor(policy, "planner"), task, EPISODES, HELD_OUT_SEED)
    alone_violations = sum(episode.violations for episode in alone)
    shielded_violations = sum(episode.violations for episode in shielded)
    assert alone_violations > 0  # the planner ignores hazards: the test can fail
    assert shielded_violations < alone_violations / 2, (alone_violations, shielded_violations)
