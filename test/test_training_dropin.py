"""Drop-in training: SEditor mixes the scripted planner's proposals into its training."""

import functools

import numpy as np
import torch

from seditor_ros.contract import layout_for_task
from seditor_ros.planner import goal_seeking_action
from seditor_ros.training.algorithms import make_algorithm
from seditor_ros.training.config import make_config

LAYOUT = layout_for_task("PointGoal1")


def editor(fraction: float):
    config = make_config("cpu", "seditor", planner_proposal_fraction=fraction)
    planner = functools.partial(goal_seeking_action, LAYOUT)
    return make_algorithm("seditor", LAYOUT.stacked_dim, config, planner=planner)


def test_planner_proposals_replace_exactly_the_chosen_rows() -> None:
    torch.manual_seed(0)
    algorithm = editor(0.5)
    observations = torch.rand(6, LAYOUT.stacked_dim)
    proposals = torch.zeros(6, 2)
    rows = torch.tensor([True, False, True, False, False, True])
    mixed = algorithm.with_planner_proposals(observations, proposals, rows)
    expected = goal_seeking_action(LAYOUT, observations[rows].numpy())
    np.testing.assert_array_equal(mixed[rows].numpy(), expected)
    assert torch.equal(mixed[~rows], proposals[~rows])
    assert torch.equal(proposals, torch.zeros(6, 2)), "the caller's proposals are not modified"


def test_paper_setting_never_consults_the_planner() -> None:
    algorithm = editor(0.0)

    def forbidden(observations: np.ndarray) -> np.ndarray:
        raise AssertionError("planner used with planner_proposal_fraction=0")

    algorithm.planner = forbidden
    actions = algorithm.act(torch.rand(8, LAYOUT.stacked_dim))
    assert actions.shape == (8, 2) and bool((actions.abs() <= 1).all())


def test_rollouts_route_the_first_envs_through_the_planner() -> None:
    algorithm = editor(0.25)
    consulted: list[int] = []

    def planner(observations: np.ndarray) -> np.ndarray:
        consulted.append(len(observations))
        return goal_seeking_action(LAYOUT, observations)

    algorithm.planner = planner
    algorithm.act(torch.rand(32, LAYOUT.stacked_dim))
    algorithm.act(torch.rand(32, LAYOUT.stacked_dim), deterministic=True)
    assert consulted == [8], "8 of 32 training envs, and never in deterministic evaluation"
