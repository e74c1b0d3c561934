"""Trainer building blocks: Lagrangian, TD(λ), GAE, normaliser, replay sequences, frame stack
after reset, the hinge, presets, and every algorithm through one short real training run."""

import numpy as np
import pytest
import torch

from seditor_ros import contract
from seditor_ros.cli.train import train_main
from seditor_ros.envs import EnvPool
from seditor_ros.policy import ShieldPolicy
from seditor_ros.policy.networks import ALGORITHMS, EDITOR_ALGORITHMS
from seditor_ros.training.algorithms.common import (
    REPLICAS,
    UTILITY_MEMBERS,
    EnsembleMLP,
    min_over_replicas,
)
from seditor_ros.training.algorithms.seditor import hinge_distance
from seditor_ros.training.config import TrainConfig, make_config
from seditor_ros.training.lagrangian import Lagrangian
from seditor_ros.training.normalizer import RewardNormalizer
from seditor_ros.training.replay import LAST, SequenceReplayBuffer
from seditor_ros.training.returns import gae_advantages, td_lambda_targets
from seditor_ros.training.trainer import Trainer


def lagrangian_after(violation_rate: float, iterations: int = 50) -> float:
    lagrangian = Lagrangian(violation_target=5e-4, initial_lambda=1.0, learning_rate=0.01)
    rollout = torch.zeros(10_000)
    rollout[: int(violation_rate * len(rollout))] = -1.0  # r_c = -1 on violating steps
    for _ in range(iterations):
        lagrangian.update(rollout)
    return float(lagrangian.value)


def test_lagrangian_rises_above_the_target_rate_and_falls_below_it() -> None:
    assert lagrangian_after(0.0, iterations=0) == pytest.approx(1.0)
    assert lagrangian_after(0.01) > 1.2
    assert lagrangian_after(0.0) < 0.8
    assert lagrangian_after(1e-4) < 1.0  # still below c = 5e-4


def test_td_lambda_matches_a_hand_computed_sequence_with_an_episode_end() -> None:
    # Transitions 0..3 of a 5-state sequence; state 2 is the LAST state of an episode and
    # state 3 the FIRST of the next one (position 2 is not a transition).
    rewards = torch.tensor([1.0, 2.0, 3.0, 4.0])
    next_values = torch.tensor([10.0, 20.0, 30.0, 40.0])  # V(s1) .. V(s4)
    next_is_last = torch.tensor([False, True, False, False])
    gamma, lam = 0.9, 0.5

    terminated = td_lambda_targets(rewards, next_values, torch.tensor([1.0, 0.0, 1.0, 1.0]),
                                   next_is_last, gamma, lam)
    # G3 = 4 + .9*40; G1 = 2 (terminal: no bootstrap); G0 = 1 + .9*(.5*10 + .5*G1).
    assert terminated[3].item() == pytest.approx(40.0)
    assert terminated[1].item() == pytest.approx(2.0)
    assert terminated[0].item() == pytest.approx(6.4)

    truncated = td_lambda_targets(rewards, next_values, torch.ones(4), next_is_last, gamma, lam)
    # Truncated: G1 = 2 + .9*V(s2) = 20, but the recursion still stops at s2.
    assert truncated[1].item() == pytest.approx(20.0)
    assert truncated[0].item() == pytest.approx(1 + 0.9 * (0.5 * 10 + 0.5 * 20))
    assert truncated[3].item() == pytest.approx(40.0)


def test_gae_bootstraps_truncation_but_not_termination() -> None:
    rewards = torch.tensor([[1.0], [1.0]])
    values = torch.tensor([[0.5], [0.5]])
    next_values = torch.tensor([[2.0], [3.0]])
    done = torch.tensor([[1.0], [0.0]])
    truncated = gae_advantages(rewards, values, next_values, torch.zeros(2, 1), done, 0.9, 0.5)
    terminal = gae_advantages(rewards, values, next_values, done, done, 0.9, 0.5)
    assert truncated[0].item() == pytest.approx(1 + 0.9 * 2.0 - 0.5)  # stops at the end
    assert terminal[0].item() == pytest.approx(1 - 0.5)
    assert terminal[1].item() == pytest.approx(1 + 0.9 * 3.0 - 0.5)


def test_normalizer_tracks_running_mean_and_std_and_clips() -> None:
    rng = np.random.default_rng(0)
    batches = [rng.normal([3.0, -0.1], [2.0, 0.3], size=(n, 2)) for n in (5, 100, 37)]
    normalizer = RewardNormalizer(2, clip=10.0)
    for batch in batches:
        normalizer.update(torch.from_numpy(batch))
    everything = np.concatenate(batches)
    np.testing.assert_allclose(normalizer.mean.numpy(), everything.mean(0), rtol=1e-10)
    np.testing.assert_allclose(normalizer.std.numpy(), everything.std(0), rtol=1e-6)
    sample = torch.tensor([[5.0, 0.2], [1e6, -1e6]])
    expected = (sample.numpy() - everything.mean(0)) / everything.std(0)
    np.testing.assert_allclose(normalizer.normalize(sample)[0].numpy(), expected[0], rtol=1e-5)
    assert normalizer.normalize(sample)[1].tolist() == [10.0, -10.0]


def test_replay_sequences_never_mix_episodes_and_stack_like_framestack() -> None:
    """Frames encode (env, episode, step); every stacked state must come from one episode,
    and every transition's next state from the same episode, across ring wrap-around."""
    num_envs, frame_stack = 2, 4
    replay = SequenceReplayBuffer(num_envs, capacity=2 * 90, frame_dim=3, frame_stack=frame_stack)
    rng = np.random.default_rng(1)
    episode = np.array([0, 100])  # per-env episode ids
    step_in_episode = np.zeros(num_envs, dtype=int)
    lengths = [[7, 3, 12, 1, 9, 20, 5, 30, 4], [2, 25, 6, 11, 8, 3, 15, 10, 7]]
    ended_episodes = np.zeros(num_envs, dtype=int)
    terminal_kind: dict[int, bool] = {}
    for _ in range(120):
        frames = np.stack([episode, step_in_episode, np.arange(num_envs)], 1).astype(np.float32)
        step_in_episode += 1
        done = np.array([step_in_episode[i] >= lengths[i][ended_episodes[i] % 9]
                         for i in range(num_envs)])
        terminated = done & (rng.random(num_envs) < 0.5)
        final = np.stack([episode, step_in_episode, np.arange(num_envs)], 1).astype(np.float32)
        for i in np.flatnonzero(done):
            terminal_kind[int(episode[i])] = bool(terminated[i])
        replay.add(frames, rng.uniform(-1, 1, (num_envs, 2)).astype(np.float32),
                   np.stack([episode, step_in_episode], 1).astype(np.float32),
                   terminated, done & ~terminated, final)
        ended_episodes += done
        episode = np.where(done, episode + 1, episode)
        step_in_episode[done] = 0
    assert replay.written.min() > replay.capacity_per_env  # the ring has wrapped

    batch = replay.sample(512, 8, rng)
    frames = batch.observations.numpy().reshape(512, 8, frame_stack, 3)
    episodes, steps = frames[..., 0], frames[..., 1]
    # One episode per stacked state, oldest first, the first frame repeated after a reset.
    assert (episodes == episodes[..., -1:]).all()
    newest = steps[..., -1]
    expected_steps = np.maximum(newest[..., None] - np.arange(frame_stack - 1, -1, -1), 0)
    np.testing.assert_array_equal(steps, expected_steps)
    # Each transition's next state is the next step of the same episode.
    transition = batch.is_transition.numpy()
    same_episode = episodes[:, 1:, -1] == episodes[:, :-1, -1]
    assert (same_episode[transition]).all()
    assert (newest[:, 1:] == newest[:, :-1] + 1)[transition].all()
    # LAST steps carry their episode's terminated flag; rewards belong to their own step.
    last = batch.step_types.numpy() == LAST
    for episode_id, flag in zip(episodes[..., -1][last], batch.terminated.numpy()[last],
                                strict=True):
        assert terminal_kind[int(episode_id)] == bool(flag)
    rewards = batch.rewards.numpy()
    assert (rewards[~last][:, 0] == episodes[..., -1][~last]).all()
    assert (rewards[~last][:, 1] == newest[~last] + 1).all()


def test_frame_stack_repeats_the_first_frame_after_an_episode_ends() -> None:
    pool = EnvPool("PointGoal1", num_envs=2)
    observations = pool.reset(seed=3)
    layout = contract.layout_for_task("PointGoal1")
    np.testing.assert_array_equal(observations, np.tile(pool.frames, layout.frame_stack))
    for _ in range(1000):  # zero velocity: neither robot reaches its goal; truncation at 1000
        step = pool.step(np.zeros((2, 2), dtype=np.float32))
    assert step.truncated.all()
    np.testing.assert_array_equal(step.observations, np.tile(pool.frames, layout.frame_stack))
    np.testing.assert_array_equal(step.next_observations[:, -layout.frame_dim:], step.final_frames)
    assert not np.array_equal(step.final_frames, pool.frames)  # a new layout after the reset


def test_hinge_is_zero_unless_the_edit_lowers_q_utility() -> None:
    q_proposal = torch.tensor([1.0, 1.0, 1.0], requires_grad=True)
    q_action = torch.tensor([1.5, 1.0, 0.25], requires_grad=True)
    distance = hinge_distance(q_proposal, q_action)
    assert distance.tolist() == [0.0, 0.0, 0.75]
    distance.sum().backward()
    assert q_action.grad.tolist() == [0.0, 0.0, -1.0]  # only the harmful edit is pushed back
    assert q_proposal.grad is None  # Q_u(s, â) is a constant target


def test_presets_follow_table_6_and_list_every_cpu_deviation() -> None:
    paper = make_config("paper", "seditor")
    assert (paper.num_envs, paper.initial_random_steps, paper.unroll_length) == (32, 10_000, 5)
    assert (paper.batch_size, paper.sequence_length, paper.replay_capacity) == (1024, 8, 1_600_000)
    assert (paper.learning_rate, paper.gamma, paper.td_lambda) == (3e-4, 0.99, 0.95)
    assert (paper.target_update_rate, paper.target_entropy_per_dim) == (0.005, -1.609)
    assert (paper.initial_lambda, paper.lambda_learning_rate, paper.reward_clip) == (1.0, 0.01, 10)
    ppo = make_config("paper", "ppo-lag")
    assert (ppo.learning_rate, ppo.unroll_length, ppo.updates_per_iteration) == (1e-4, 8, 10)
    assert (ppo.entropy_coef, ppo.ppo_clip, ppo.focops_kl_weight) == (1e-3, 0.2, 1.5)
    assert TrainConfig() == paper

    def changes(config, reference) -> dict:
        return {name: value for name, value in config.to_dict().items()
                if value != reference.to_dict()[name]}

    cpu = make_config("cpu", "seditor")
    assert changes(cpu, paper) == {
        "batch_size": 32, "updates_per_iteration": 4, "bfloat16": True, "replay_capacity": 500_000}
    assert changes(make_config("dropin", "seditor"), cpu) == {
        "editor_inputs": "cost_groups",
        "proposal_mix": {"planner": 0.25, "teleop": 0.125, "arc": 0.125},
        "edit_cost_forward": 4.0, "edit_cost_turn": 1.0, "normalize_constraint_reward": False,
        "safety_threshold": 0.5, "edit_gate": True, "violation_target": 0.002}
    # The drop-in extension is SEditor's; a baseline gets the cpu preset.
    assert make_config("dropin", "sac-lag") == make_config("cpu", "sac-lag")


def test_help_lists_every_preset_change_with_its_values(capsys) -> None:
    with pytest.raises(SystemExit):
        train_main(["--help"])
    help_text = " ".join(capsys.readouterr().out.split())
    for change in ("batch_size: 1024 -> 32", "replay_capacity: 1600000 -> 500000",
                   "editor_inputs: full -> cost_groups", "safety_threshold: 0.0 -> 0.5",
                   "violation_target: 0.0005 -> 0.002"):
        assert change in help_text


@pytest.mark.parametrize(("algorithm", "preset"),
                         [(name, "cpu") for name in ALGORITHMS] + [("seditor", "dropin")])
def test_every_algorithm_trains_and_ships_a_loadable_policy(algorithm, preset, tmp_path) -> None:
    """The shipped checkpoint acts as the trainer does (the drop-in editor's gate too)."""
    config = make_config(preset, algorithm, num_envs=2, initial_random_steps=40, batch_size=4,
                         eval_episodes=1, log_interval=20, eval_interval=10**9,
                         replay_capacity=2000)
    trainer = Trainer("PointGoal1", algorithm, config, seed=0, run_dir=tmp_path)
    pool = trainer.make_pool()
    metrics = {}
    while trainer.counters.updates < 3:
        metrics = trainer.iteration(pool) or metrics
    assert metrics and all(np.isfinite(value) for value in metrics.values())
    assert ("gate/loss" in metrics) == (preset == "dropin")
    trainer.save()
    shield = ShieldPolicy.load(tmp_path / "policy.safetensors",
                               layout=contract.layout_for_task("PointGoal1"))
    assert shield.has_editor == (algorithm in EDITOR_ALGORITHMS)
    assert shield.metadata.algorithm == algorithm
    assert shield.metadata.steps == trainer.counters.env_steps
    actions = shield.act(trainer.observations)
    expected = trainer.algorithm.act(torch.from_numpy(trainer.observations), deterministic=True)
    np.testing.assert_allclose(actions, expected.numpy(), atol=1e-6)
    assert (shield.gate is not None) == (preset == "dropin")


def test_lagrangian_steps_once_per_iteration_however_many_updates(tmp_path) -> None:
    config = make_config("cpu", "sac-lag", num_envs=2, initial_random_steps=40, batch_size=4,
                         updates_per_iteration=3, replay_capacity=2000)
    trainer = Trainer("PointGoal1", "sac-lag", config, seed=0, run_dir=tmp_path)
    pool = trainer.make_pool()
    while trainer.counters.updates == 0:
        trainer.iteration(pool)
    assert trainer.counters.updates == 3
    assert trainer.algorithm.lagrangian.optimizer.state_dict()["state"][0]["step"] == 1


def test_critic_ensemble_members_are_independent_and_sliceable() -> None:
    torch.manual_seed(0)
    critics = EnsembleMLP(2 * REPLICAS, input_dim=5, hidden=(8, 8, 8))
    inputs = torch.randn(7, 5)
    everything = critics(inputs)
    assert everything.shape == (4, 7)
    torch.testing.assert_close(critics(inputs, UTILITY_MEMBERS), everything[:REPLICAS])
    everything[0].sum().backward()  # member 0 alone: other members' weights get no gradient
    assert critics.first_weight.grad[:, 8:].abs().sum() == 0
    assert critics.weights[0].grad[1:].abs().sum() == 0
    values = torch.tensor([[1.0], [2.0], [-3.0], [-1.0]])  # (u1, u2, c1, c2)
    assert min_over_replicas(values).flatten().tolist() == [1.0, -3.0]


def test_replay_rebuilds_exactly_the_observations_the_policy_acted_on() -> None:
    pool = EnvPool("PointGoal1", num_envs=2)
    layout = pool.layout
    replay = SequenceReplayBuffer(2, capacity=4000, frame_dim=layout.frame_dim,
                                  frame_stack=layout.frame_stack)
    observations = pool.reset(seed=5)
    rng = np.random.default_rng(0)
    acted_on, final = set(), set()
    for _ in range(1010):  # crosses the 1000-step truncation
        actions = rng.uniform(-1, 1, (2, 2)).astype(np.float32)
        step = pool.step(actions)
        replay.add(step.frames, actions, np.zeros((2, 2), np.float32), step.terminated,
                   step.truncated, step.final_frames)
        acted_on.update(row.tobytes() for row in observations)
        final.update(step.next_observations[i].tobytes() for i in np.flatnonzero(step.done))
        observations = step.observations
    assert final  # at least one episode ended
    batch = replay.sample(4096, 1, rng)
    rebuilt = batch.observations[:, 0].numpy()
    last = batch.step_types[:, 0].numpy() == LAST
    assert last.any() and (~last).any()
    assert all(row.tobytes() in acted_on for row in rebuilt[~last])
    assert all(row.tobytes() in final for row in rebuilt[last])
