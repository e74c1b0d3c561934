"""Training hyperparameters: one dataclass, the `paper` preset (table 6 of the SEditor
appendix) and the `cpu` preset (what runs fast on two cores), with every deviation listed."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

from seditor_ros.policy.networks import ALGORITHMS

ON_POLICY_ALGORITHMS = ("ppo-lag", "focops")


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one training run (network sizes live in policy.networks)."""

    # --- data collection
    num_envs: int = 32
    """Parallel environments (stepped in this process)."""
    initial_random_steps: int = 10_000
    """Env steps (all envs together) of uniform random actions before the first update."""
    unroll_length: int = 5
    """Steps per env per training iteration (table 6: training interval)."""
    # --- optimisation
    learning_rate: float = 3e-4
    """Adam learning rate of policies, critics and temperatures."""
    batch_size: int = 1024
    """Sequences per mini-batch (off-policy); on-policy updates use the whole rollout."""
    sequence_length: int = 8
    """Length of the sampled sequences for TD(λ) / GAE."""
    updates_per_iteration: int = 1
    """Gradient updates per training iteration (off-policy: mini-batches; PPO-Lag and
    FOCOPS: epochs over the whole rollout)."""
    replay_capacity: int = 1_600_000
    """Transitions kept in the replay buffer (all envs together)."""
    gamma: float = 0.99
    """Discount of both reward dimensions."""
    td_lambda: float = 0.95
    """λ of TD(λ) targets (off-policy) and of GAE (on-policy)."""
    target_update_rate: float = 0.005
    """Polyak τ of the target critics, applied every update."""
    reward_clip: float = 10.0
    """Normalised rewards are clipped to ±this."""
    # --- entropy
    target_entropy_per_dim: float = -1.609
    """SAC-style temperature target, per action dimension (per policy for SEditor)."""
    initial_alpha: float = 1.0
    """Initial entropy temperature(s)."""
    entropy_coef: float = 1e-3
    """Fixed entropy bonus of PPO-Lag."""
    # --- Lagrangian
    violation_target: float = 5e-4
    """c: target violations per step; the Lagrangian's threshold is -c on r_c."""
    initial_lambda: float = 1.0
    """Initial Lagrange multiplier λ = softplus(λ0)."""
    lambda_learning_rate: float = 0.01
    """Adam learning rate of λ0."""
    # --- PPO-Lag / FOCOPS
    ppo_clip: float = 0.2
    """PPO ratio clipping."""
    focops_kl_weight: float = 1.5
    """FOCOPS temperature ν of the KL term."""
    focops_trust_region: float = 0.02
    """FOCOPS: states whose KL(new‖old) exceeds this get no policy gradient."""
    # --- drop-in training (not in the paper)
    planner_proposal_fraction: float = 0.0
    """SEditor only: share of proposals taken from the scripted goal-seeking planner
    (seditor_ros.planner) instead of UM — that share of the training envs executes the
    planner's proposals through SE, and that share of SE's training proposals is the
    planner's. 0 is the paper; > 0 trains the editor to shield a source it was not
    trained with."""
    # --- bookkeeping (not in table 6)
    eval_interval: int = 100_000
    """Env steps between deterministic evaluations."""
    eval_episodes: int = 10
    """Episodes per periodic evaluation (run in parallel envs)."""
    checkpoint_interval: int = 50_000
    """Env steps between checkpoints (policy + full trainer state)."""
    log_interval: int = 5_000
    """Env steps between metrics.csv / TensorBoard rows."""
    torch_threads: int = 1
    """torch intra-op threads (the machine has 2 cores; env stepping uses the other)."""
    bfloat16: bool = False
    """Run hidden-layer matmuls of updates in bfloat16 (CPU autocast; weights, output
    layers, Beta heads and losses stay float32). Fast only on CPUs with AMX."""

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


PAPER_ON_POLICY = {
    "learning_rate": 1e-4,
    "unroll_length": 8,
    "batch_size": 256,
    "updates_per_iteration": 10,
    "initial_random_steps": 0,
}
"""Table 6, PPO-Lag and FOCOPS columns (the defaults above are the SAC / SEditor columns)."""

CPU_DEVIATIONS: dict[str, tuple[Any, str]] = {
    "batch_size": (
        32,
        "1024 sequences x 8 steps cost ~2 s per update on one CPU core; on two cores more, "
        "smaller updates learn far more per wall-clock minute than few large ones",
    ),
    "updates_per_iteration": (
        4,
        "with batch 32, 4 updates per 160 env steps (25,000 per 1 M steps) keep 1 M SEditor "
        "steps under 30 min; table 6's 1 update of 1024 learns almost nothing in that time",
    ),
    "bfloat16": (
        True,
        "hidden-layer matmuls in bfloat16 (AMX) make updates ~1.7x faster; output layers, "
        "Beta heads, losses and weights stay float32 (the paper trains in float32 on a GPU)",
    ),
    "replay_capacity": (
        500_000,
        "1.6 M single frames of PointGoal1 are 1.3 GB of RAM; 0.5 M (0.4 GB) still holds "
        "the last ~500 episodes",
    ),
}
"""cpu preset: field -> (value, why it differs from table 6). Applies to off-policy algorithms."""


def make_config(preset: str, algorithm: str, **overrides: Any) -> TrainConfig:
    """The `paper` or `cpu` preset for an algorithm, with explicit overrides on top."""
    if algorithm not in ALGORITHMS:
        raise ValueError(f"unknown algorithm {algorithm!r}; expected {', '.join(ALGORITHMS)}")
    values: dict[str, Any] = {}
    if algorithm in ON_POLICY_ALGORITHMS:
        values.update(PAPER_ON_POLICY)
    elif preset == "cpu":
        values.update({field: value for field, (value, _) in CPU_DEVIATIONS.items()})
    if preset not in ("paper", "cpu"):
        raise ValueError(f"unknown preset {preset!r}; expected paper or cpu")
    values.update(overrides)
    return TrainConfig(**values)


def describe_cpu_deviations() -> str:
    """The cpu preset's deviations from table 6, for --help and the README."""
    paper = TrainConfig()
    return "\n".join(
        f"  {field}: {getattr(paper, field)} -> {value} ({reason})"
        for field, (value, reason) in CPU_DEVIATIONS.items()
    )
