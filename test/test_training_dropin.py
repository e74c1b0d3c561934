"""Drop-in training: SEditor edits proposals of foreign sources as well as its UM's, and its
editor sees no goal."""

import numpy as np
import pytest
import torch

from seditor_ros.contract import editor_layout, layout_for_task
from seditor_ros.planner import goal_seeking_action
from seditor_ros.training.algorithms import make_algorithm
from seditor_ros.training.config import make_config

LAYOUT = layout_for_task("PointGoal1")


class Recorder:
    """A foreign proposer stub that records how many rows it was asked for."""

    def __init__(self, value: float) -> None:
        self.value = value
        self.calls: list[int] = []

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        self.calls.append(len(observations))
        return np.full((len(observations), 2), self.value, dtype=np.float32)


def editor(preset: str = "dropin", **overrides):
    return make_algorithm("seditor", LAYOUT, make_config(preset, "seditor", **overrides))


def test_rollouts_route_the_first_envs_through_each_foreign_source() -> None:
    algorithm = editor()
    recorders = {name: Recorder(value) for name, value in
                 (("planner", 0.9), ("teleop", -0.9), ("arc", 0.1))}
    algorithm.proposers = recorders
    actions = algorithm.act(torch.rand(32, LAYOUT.stacked_dim))
    algorithm.act(torch.rand(32, LAYOUT.stacked_dim), deterministic=True)
    # 8 planner, 4 teleop, 4 arc envs of 32; never in deterministic evaluation.
    assert {name: r.calls for name, r in recorders.items()} == {
        "planner": [8], "teleop": [4], "arc": [4]}
    assert actions.shape == (32, 2) and bool((actions.abs() <= 1).all())


def test_paper_setting_never_consults_a_foreign_source() -> None:
    algorithm = editor("cpu")
    recorders = {name: Recorder(0.0) for name in algorithm.proposers}
    algorithm.proposers = recorders
    algorithm.act(torch.rand(8, LAYOUT.stacked_dim))
    proposals = torch.rand(64, 2)
    assert torch.equal(algorithm.se_training_proposals(torch.rand(64, LAYOUT.stacked_dim),
                                                       proposals), proposals)
    assert all(not r.calls for r in recorders.values())


def test_editor_training_proposals_mix_planner_and_random_commands() -> None:
    torch.manual_seed(0)
    algorithm = editor()
    states = torch.rand(4000, LAYOUT.stacked_dim)
    um_proposals = torch.full((4000, 2), 0.123)
    mixed = algorithm.se_training_proposals(states, um_proposals)
    from_um = (mixed == 0.123).all(-1)
    planned = torch.from_numpy(goal_seeking_action(LAYOUT, states.numpy()))
    from_planner = (mixed == planned).all(-1) & ~from_um
    random = ~from_um & ~from_planner
    assert from_um.float().mean() == pytest.approx(0.5, abs=0.03)
    assert from_planner.float().mean() == pytest.approx(0.25, abs=0.03)
    assert random.float().mean() == pytest.approx(0.25, abs=0.03)
    assert mixed[random].min() < -0.9 and mixed[random].max() > 0.9  # uniform over [-1, 1]
    assert torch.equal(um_proposals, torch.full((4000, 2), 0.123)), "input not modified"


def test_the_drop_in_editor_input_has_no_goal_lidar() -> None:
    algorithm = editor()
    inputs = algorithm.se_input(torch.rand(3, LAYOUT.stacked_dim), torch.zeros(3, 2))
    assert inputs.shape == (3, editor_layout(LAYOUT, "cost_groups").stacked_dim + 2)
    assert algorithm.se.input_dim == inputs.shape[1]
    assert editor("cpu").se.input_dim == LAYOUT.stacked_dim + 2


def test_inconsistent_drop_in_settings_are_refused() -> None:
    with pytest.raises(ValueError, match="normalize_constraint_reward=False"):
        make_config("cpu", "seditor", safety_threshold=0.1)
    with pytest.raises(ValueError, match="editor_inputs must be one of"):
        make_config("dropin", "seditor", editor_inputs="goal_only")
    with pytest.raises(ValueError, match="add up to"):
        make_config("dropin", "seditor", planner_proposal_fraction=0.9)


def test_a_margin_gate_opens_only_where_editing_helps() -> None:
    """Absolute labels follow the critics' risk of the place; margin labels follow what
    SE's edit buys: an editor whose edit is the proposal itself buys nothing anywhere."""
    torch.manual_seed(0)
    states = torch.randn(256, LAYOUT.stacked_dim)
    proposals = torch.rand(256, 2) * 2 - 1
    absolute = editor(safety_threshold=1e-6)
    assert 0.1 < absolute.gate_labels(states, proposals).mean() < 0.9  # fresh critics: ±
    margin = editor(safety_threshold=1e-6, gate_margin=0.1)
    margin.critics.load_state_dict(absolute.critics.state_dict())
    with torch.no_grad():  # SE's deterministic Δa = 0: the edit is the proposal
        margin.se.head.weight.zero_()
        margin.se.head.bias.zero_()
    assert margin.gate_labels(states, proposals).sum() == 0
    with pytest.raises(ValueError, match="gate_margin"):
        make_config("dropin", "seditor", gate_margin=-0.1)
