"""Seed spaces never overlap; the foreign proposers behave as their names say."""

import itertools

import numpy as np
import pytest

from seditor_ros import seeds
from seditor_ros.contract import layout_for_task
from seditor_ros.planner import goal_seeking_action
from seditor_ros.proposers import (
    ARC_FORWARD,
    ARC_TURN,
    FOREIGN_PROPOSERS,
    TELEOP_CRUISE,
    TELEOP_SPREAD,
    ArcProposer,
    TeleopProposer,
)

LAYOUT = layout_for_task("PointGoal1")


def test_seed_spaces_are_disjoint_within_and_across_training_seeds() -> None:
    spaces = {seed: seeds.seed_spaces(seed) for seed in (0, 1, 9, 10, 20, 99, 999)}
    for seed, own in spaces.items():
        for (name_a, a), (name_b, b) in itertools.combinations(own.items(), 2):
            assert not set(a) & set(b), (seed, name_a, name_b)
    for (seed_a, a), (seed_b, b) in itertools.combinations(spaces.items(), 2):
        for name in ("training", "periodic_evaluation"):
            assert not set(a[name]) & set(b[name]), (seed_a, seed_b, name)
        assert not set(a["training"]) & (set(b["screening"]) | set(b["held_out"]))


def test_the_trainer_uses_its_spaces_and_refuses_out_of_range_seeds(tmp_path, monkeypatch) -> None:
    """A real run of seed 7, resumed once: every env it resets (training, periodic
    evaluation) starts from a generator of seed 7's own spaces, a resume from fresh ones."""
    from seditor_ros.envs import EnvPool
    from seditor_ros.training.config import make_config
    from seditor_ros.training.trainer import Trainer

    generators: list[range] = []
    reset = EnvPool.reset

    def recording_reset(pool: EnvPool, seed: int):
        generators.append(range(seed, seed + pool.num_envs))
        return reset(pool, seed)

    monkeypatch.setattr(EnvPool, "reset", recording_reset)
    config = make_config("cpu", "sac-lag", num_envs=2, initial_random_steps=40, batch_size=4,
                         sequence_length=2, eval_interval=40, eval_episodes=2,
                         checkpoint_interval=40, log_interval=40, replay_capacity=1000,
                         bfloat16=False)
    Trainer("PointGoal1", "sac-lag", config, seed=7, run_dir=tmp_path).train(40, progress=False)
    Trainer.resume(tmp_path).train(80, progress=False)
    space = seeds.seed_spaces(7)
    training = [used for used in generators if used[0] in space["training"]]
    evaluation = [used for used in generators if used[0] in space["periodic_evaluation"]]
    assert len(training) + len(evaluation) == len(generators)  # nothing else
    assert [used[0] for used in training] == [seeds.training_seed(7, 0), seeds.training_seed(7, 1)]
    assert all(set(used) <= set(space["training"]) for used in training)
    assert evaluation and all(used == range(seeds.periodic_evaluation_seed(7),
                                            seeds.periodic_evaluation_seed(7) + 2)
                              for used in evaluation)
    last_env = seeds.training_seed(7, seeds.MAX_RESUMES - 1) + seeds.MAX_ENVS - 1
    assert last_env in space["training"]
    with pytest.raises(ValueError, match=r"training seeds are 0 \.\. 999"):
        seeds.training_seed(1000, 0)
    with pytest.raises(ValueError, match="resumes"):
        seeds.training_seed(0, seeds.MAX_RESUMES)


def test_an_arc_is_constant_within_an_episode_and_redrawn_at_a_start() -> None:
    arc = ArcProposer(seed=3)
    observations = np.zeros((4, LAYOUT.stacked_dim), np.float32)
    first = arc(observations, np.ones(4, bool))
    assert np.array_equal(arc(observations, np.zeros(4, bool)), first)
    assert np.all((first[:, 0] >= ARC_FORWARD[0]) & (first[:, 0] <= ARC_FORWARD[1]))
    assert np.all((first[:, 1] >= ARC_TURN[0]) & (first[:, 1] <= ARC_TURN[1]))
    restarted = arc(observations, np.array([False, True, False, False]))
    assert np.array_equal(restarted[[0, 2, 3]], first[[0, 2, 3]])
    assert not np.array_equal(restarted[1], first[1])
    # Row i's episodes depend on row i's generator only.
    assert np.array_equal(ArcProposer(seed=3)(observations[:2], np.ones(2, bool)), first[:2])


def test_teleop_drifts_smoothly_around_its_cruise_command() -> None:
    teleop = TeleopProposer(control_dt=0.02, seed=0)
    observations = np.zeros((8, LAYOUT.stacked_dim), np.float32)
    commands = [teleop(observations, np.zeros(8, bool)) for _ in range(5000)]
    commands = np.stack(commands)  # (T, 8, 2)
    assert np.all(np.abs(commands) <= 1.0)
    step_change = np.abs(np.diff(commands, axis=0)).mean()
    assert step_change < 0.1  # a random walk, not white noise
    settled = commands[500:].reshape(-1, 2)
    np.testing.assert_allclose(settled.mean(0), TELEOP_CRUISE, atol=0.1)
    assert np.all(settled.std(0) > 0.5 * np.array(TELEOP_SPREAD))


def test_every_foreign_source_proposes_valid_actions() -> None:
    observations = np.random.default_rng(0).random((5, LAYOUT.stacked_dim), dtype=np.float32)
    for name, make in FOREIGN_PROPOSERS.items():
        proposals = make(LAYOUT, 0)(observations, np.ones(5, bool))
        assert proposals.shape == (5, 2) and proposals.dtype == np.float32, name
        assert np.all(np.abs(proposals) <= 1.0), name
    planner = FOREIGN_PROPOSERS["planner"](LAYOUT, 0)
    np.testing.assert_array_equal(planner(observations, np.ones(5, bool)),
                                  goal_seeking_action(LAYOUT, observations))


def test_held_out_blocks_are_claimed_once_each_lowest_fresh_first(tmp_path) -> None:
    registry = tmp_path / "blocks.json"
    assert seeds.block_uses(registry) == []
    first = seeds.claim_fresh_block("report A", registry)
    second = seeds.claim_fresh_block("report B", registry)
    assert (first.block, second.block) == (0, 1) and second.seed == 20_010
    assert seeds.claim_fresh_block("report A", registry) == first  # its rows share a block
    assert [use.report for use in seeds.block_uses(registry)] == ["report A", "report B"]
    for block in (0, 1, 999):
        assert seeds.held_out_block(seeds.block_seed(block)) == block
        assert seeds.held_out_block(seeds.block_seed(block) + 9) == block
    assert seeds.held_out_block(seeds.SCREENING_SEED) is None
    with pytest.raises(ValueError, match=r"0 \.\. 999"):
        seeds.block_seed(1000)


def test_the_committed_registry_records_the_blocks_reports_have_used() -> None:
    used = [use.block for use in seeds.block_uses()]
    assert used[:2] == [0, 1] and len(used) == len(set(used))


def test_an_evaluation_on_a_block_seed_stays_inside_the_block() -> None:
    from seditor_ros.assessment.episodes import EVALUATION_ENVS

    assert EVALUATION_ENVS == seeds.BLOCK_GENERATORS
    assert set(seeds.seed_spaces(0)["held_out"]).isdisjoint(seeds.seed_spaces(0)["screening"])


def test_seditor_eval_claims_a_fresh_block_and_says_when_a_block_is_not_fresh(
    tmp_path, monkeypatch, capsys
) -> None:
    import json
    import shutil

    from test_nodes_support import random_checkpoint

    from seditor_ros.cli.evaluate import eval_main

    registry = tmp_path / "held_out_blocks.json"
    shutil.copy(seeds.REGISTRY, registry)
    monkeypatch.setattr(seeds, "REGISTRY", registry)
    checkpoint = str(random_checkpoint(tmp_path))
    fresh = seeds.block_seed(len(seeds.block_uses()))
    eval_main(["--checkpoint", checkpoint, "--episodes", "1", "--json", "--no-baseline",
               "--fresh-block", "test report"])
    output = capsys.readouterr()
    assert json.loads(output.out)["seed"] == fresh and "not fresh" not in output.err
    assert seeds.block_uses()[-1].report == "test report"
    eval_main(["--checkpoint", checkpoint, "--episodes", "1", "--json", "--no-baseline",
               "--seed", str(fresh)])
    assert "was reported before (test report)" in capsys.readouterr().err
