"""Drop-in training: SEditor edits proposals of foreign sources as well as its UM's, and its
editor sees no goal."""

import copy

import numpy as np
import pytest
import torch

from seditor_ros.contract import editor_layout, layout_for_task
from seditor_ros.planner import goal_seeking_action
from seditor_ros.training.algorithms import make_algorithm
from seditor_ros.training.config import make_config
from seditor_ros.training.replay import MID, SequenceBatch
from seditor_ros.training.trainer import Trainer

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
    mixed, foreign = algorithm.se_training_proposals(torch.rand(64, LAYOUT.stacked_dim),
                                                     proposals)
    assert torch.equal(mixed, proposals) and not foreign.any()
    assert all(not r.calls for r in recorders.values())


def test_editor_training_proposals_mix_planner_and_random_commands() -> None:
    torch.manual_seed(0)
    algorithm = editor()
    states = torch.rand(4000, LAYOUT.stacked_dim)
    um_proposals = torch.full((4000, 2), 0.123)
    mixed, foreign = algorithm.se_training_proposals(states, um_proposals)
    from_um = (mixed == 0.123).all(-1)
    assert torch.equal(foreign, ~from_um)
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
        make_config("dropin", "seditor", **{"proposal_mix.planner": 0.9})
    with pytest.raises(ValueError, match="foreign_bootstrap needs foreign proposers"):
        make_config("cpu", "seditor", foreign_bootstrap=True)


def test_a_margin_gate_opens_only_where_editing_helps() -> None:
    """Absolute labels follow the critics' risk of the place; margin labels follow what
    SE's edit buys: an editor whose edit is the proposal itself buys nothing anywhere."""
    torch.manual_seed(0)
    states = torch.randn(256, LAYOUT.stacked_dim)
    proposals = torch.rand(256, 2) * 2 - 1
    absolute = editor(safety_threshold=1e-6)
    own = torch.zeros(256, dtype=torch.bool)
    assert 0.1 < absolute.gate_labels(states, proposals, own).mean() < 0.9  # fresh critics: ±
    margin = editor(safety_threshold=1e-6, gate_margin=1e-4)
    margin.critics.load_state_dict(absolute.critics.state_dict())
    with torch.no_grad():  # an SE whose edits differ widely from the proposals
        margin.se.head.weight.normal_(0.0, 1.0)
    # Labels open where the edit lowers the critics' risk, and only there.
    assert 0.1 < margin.gate_labels(states, proposals, own).mean() < 0.9
    with torch.no_grad():  # SE's deterministic Δa = 0: the edit is the proposal
        margin.se.head.weight.zero_()
        margin.se.head.bias.zero_()
    assert margin.gate_labels(states, proposals, own).sum() == 0
    with pytest.raises(ValueError, match="gate_margin"):
        make_config("dropin", "seditor", gate_margin=-0.1)


def sequences(envs: list[int], length: int = 3) -> SequenceBatch:
    """Random MID-step sequences of the given training envs."""
    count = len(envs)
    return SequenceBatch(
        observations=torch.rand(count, length, LAYOUT.stacked_dim),
        actions=torch.rand(count, length, 2) * 2 - 1,
        proposals=torch.rand(count, length, 2) * 2 - 1,
        rewards=torch.rand(count, length, 2),
        step_types=torch.full((count, length), MID),
        terminated=torch.zeros(count, length, dtype=torch.bool),
        envs=torch.tensor(envs),
    )


def foreign_targets(algorithm, batch: SequenceBatch) -> tuple[torch.Tensor, torch.Tensor]:
    torch.manual_seed(1)  # the same SE samples each call
    inputs, targets, _ = algorithm.foreign_critic_rows(batch)
    return inputs, targets


def test_foreign_bootstrap_values_what_the_source_proposes_next() -> None:
    """Only sequences of foreign-driven envs train the critics behind a foreign source, at
    flag 1, and their targets follow the source's stored next proposal, not UM."""
    algorithm = editor(foreign_bootstrap=True)
    assert algorithm.num_foreign_envs == 16  # of 32: planner 8, teleop 4, arc 4
    batch = sequences([0, 20, 15, 31])
    inputs, targets = foreign_targets(algorithm, batch)
    assert inputs.shape == (2 * 2, LAYOUT.stacked_dim + 2 + 1)
    assert torch.equal(inputs[:, -1], torch.ones(4))
    assert torch.equal(inputs[:2, :LAYOUT.stacked_dim], batch.observations[0, :2])
    assert torch.equal(inputs[2:, :LAYOUT.stacked_dim], batch.observations[2, :2])

    own_changed = copy.deepcopy(batch)
    own_changed.proposals[1] = -own_changed.proposals[1]
    with torch.no_grad():
        algorithm.um.head.bias.add_(1.0)
    torch.testing.assert_close(foreign_targets(algorithm, own_changed)[1], targets)

    source_changed = copy.deepcopy(batch)
    source_changed.proposals[0, 2] = -source_changed.proposals[0, 2]
    changed = foreign_targets(algorithm, source_changed)[1]
    assert not torch.allclose(changed[:, 1], targets[:, 1])  # bootstraps from step 2
    torch.testing.assert_close(changed[:, 2:], targets[:, 2:])  # another sequence


def test_foreign_bootstrap_trains_on_every_transition_and_again_behind_foreign_sources() -> None:
    """The same transitions, once from foreign-driven envs (0, 1) and once relabelled as
    UM-driven (20, 21): with foreign_bootstrap the critics learn something else from the
    first (the second pass at flag 1), without it exactly the same."""
    torch.manual_seed(0)
    batch = sequences([0, 1, 20, 30])
    relabelled = copy.deepcopy(batch)
    relabelled.envs = torch.tensor([20, 21, 20, 30])

    def critics_after_one_update(source: SequenceBatch, **overrides) -> list[torch.Tensor]:
        algorithm = editor(**overrides)
        torch.manual_seed(1)
        metrics = algorithm.update(copy.deepcopy(source))
        assert np.isfinite(metrics["loss/critic"])
        return [tensor.clone() for tensor in algorithm.critics.state_dict().values()]

    def same(a: list[torch.Tensor], b: list[torch.Tensor]) -> bool:
        return all(torch.equal(x, y) for x, y in zip(a, b, strict=True))

    assert not same(critics_after_one_update(batch, foreign_bootstrap=True),
                    critics_after_one_update(relabelled, foreign_bootstrap=True))
    assert same(critics_after_one_update(batch), critics_after_one_update(relabelled))
    metrics = editor(foreign_bootstrap=True).update(batch)
    assert np.isfinite(metrics["q/constraint_foreign"])
    assert "q/constraint_foreign" not in editor().update(batch)


def test_a_batch_without_foreign_driven_sequences_trains_the_critics_once() -> None:
    """A small batch can hold no sequence of a foreign-driven env (batch 8 of 4 envs)."""
    algorithm = editor(foreign_bootstrap=True)
    metrics = algorithm.update(sequences([20, 25, 30, 31]))
    assert np.isfinite(metrics["loss/critic"]) and "q/constraint_foreign" not in metrics


def test_the_replay_keeps_each_sources_proposal_beside_the_executed_action(tmp_path) -> None:
    config = make_config("dropin", "seditor", num_envs=4, initial_random_steps=0,
                         replay_capacity=2000, unroll_length=1, foreign_bootstrap=True)
    trainer = Trainer("PointGoal1", "seditor", config, seed=0, run_dir=tmp_path)
    pool = trainer.make_pool()
    trainer.iteration(pool)
    observations = trainer.observations
    trainer.iteration(pool)
    replay = trainer.feed.replay
    slot = (replay.written - 1) % replay.capacity_per_env
    stored = replay.proposals[np.arange(4), slot]
    # Env 0 is the planner's (4 envs: round(0.25 * 4) = 1, teleop and arc none).
    np.testing.assert_allclose(stored[0], goal_seeking_action(LAYOUT, observations)[0])
    assert not np.allclose(stored[1:], goal_seeking_action(LAYOUT, observations)[1:])


def test_the_proposal_mix_is_one_validated_value() -> None:
    from seditor_ros.training.config import ProposalMix

    mix = make_config("dropin", "seditor").proposal_mix
    assert mix == ProposalMix(planner=0.25, teleop=0.125, arc=0.125) and mix.foreign == 0.5
    assert list(mix.shares()) == ["planner", "teleop", "arc"]
    for shares in ((0.5, 0.5, 0.25), (-0.1, 0.0, 0.0)):
        with pytest.raises(ValueError, match="add up to at most 1"):
            ProposalMix(*shares)


def test_one_share_of_the_mix_is_set_by_its_dotted_name_and_old_records_still_load() -> None:
    from seditor_ros.cli.overrides import parse_overrides
    from seditor_ros.training.config import ProposalMix, TrainConfig

    config = make_config("dropin", "seditor", **parse_overrides(["proposal_mix.planner=0.375"]))
    assert config.proposal_mix == ProposalMix(planner=0.375, teleop=0.125, arc=0.125)
    assert TrainConfig.from_dict(config.to_dict()) == config
    # Checkpoints and run directories written before ProposalMix record three fields.
    legacy = {**make_config("dropin", "seditor").to_dict(), "planner_proposal_fraction": 0.5}
    legacy.pop("proposal_mix")
    assert TrainConfig.from_dict(legacy).proposal_mix == ProposalMix(planner=0.5)
    for pair, error in (("proposal_mix=0.5", "set its fields one by one"),
                        ("proposal_mix.pilot=0.5", "unknown field 'pilot'"),
                        ("proposal_mix.arc=lots", "proposal_mix.arc='lots': arc is a float"),
                        ("batch_size.planner=1", "batch_size is a int: it has no field")):
        with pytest.raises(SystemExit, match=error):
            parse_overrides([pair])
