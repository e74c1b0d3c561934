"""A tiny real SEditor run on PointGoal1 (fixed seed), with the drop-in recipe (whose
planner envs drive into hazards): the Lagrangian and the constraint critic respond in the
right direction."""

import numpy as np
import torch

from seditor_ros.training.algorithms.common import CONSTRAINT, REPLICAS
from seditor_ros.training.config import make_config
from seditor_ros.training.replay import LAST
from seditor_ros.training.trainer import Trainer


def test_short_seditor_run_learns_where_violations_are(tmp_path) -> None:
    config = make_config("dropin", "seditor", num_envs=8, initial_random_steps=2000, batch_size=32,
                         replay_capacity=50_000)
    trainer = Trainer("PointGoal1", "seditor", config, seed=0, run_dir=tmp_path)
    pool = trainer.make_pool()
    while trainer.counters.env_steps < 8000:
        trainer.iteration(pool)

    # Rollouts violate on a few % of steps, far above c = 2e-3: λ must rise.
    assert trainer.stats.violation_rate() > 3 * config.violation_target
    assert trainer.algorithm.lagrange_multiplier > 1.05

    # The constraint critic ranks the (s, a) pairs that violated below the safe ones.
    batch = trainer.feed.replay.sample(2048, 2, np.random.default_rng(0))
    valid = batch.step_types[:, 0] != LAST
    violated = (batch.rewards[:, 0, 1] < 0) & valid
    safe = (batch.rewards[:, 0, 1] == 0) & valid
    assert violated.sum() >= 10
    with torch.no_grad():
        inputs = torch.cat([batch.observations[:, 0], batch.actions[:, 0]], -1)
        q = trainer.algorithm.critics(inputs)
    # Raw units (minus expected discounted violating steps): a violation costs 1 at once.
    q_constraint = q[CONSTRAINT * REPLICAS :].min(0).values
    assert q_constraint[violated].mean() < q_constraint[safe].mean() - 0.5
