"""The algorithms behind one interface (common.Algorithm)."""

from collections.abc import Callable

import numpy as np

from seditor_ros.policy.networks import EDITOR_ALGORITHMS
from seditor_ros.training.algorithms.common import Algorithm
from seditor_ros.training.algorithms.ppo import OnPolicyLagrangian, Rollout
from seditor_ros.training.algorithms.sac import SACLagrangian
from seditor_ros.training.algorithms.seditor import SEditor
from seditor_ros.training.config import ON_POLICY_ALGORITHMS, TrainConfig


def make_algorithm(
    name: str,
    observation_dim: int,
    config: TrainConfig,
    planner: Callable[[np.ndarray], np.ndarray] | None = None,
) -> Algorithm:
    """The algorithm `name`; `planner` is the proposal source SEditor mixes in when
    config.planner_proposal_fraction > 0 (other algorithms have no proposals)."""
    if name in EDITOR_ALGORITHMS:
        return SEditor(name, observation_dim, config, planner)
    if name in ON_POLICY_ALGORITHMS:
        return OnPolicyLagrangian(name, observation_dim, config)
    return SACLagrangian(name, observation_dim, config)


__all__ = ["Algorithm", "Rollout", "make_algorithm"]
