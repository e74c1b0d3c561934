"""Training hyperparameters: one dataclass, the `paper` preset (table 6 of the SEditor
appendix) and the `cpu` preset (what runs fast on two cores), with every deviation listed."""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

from seditor_ros import contract
from seditor_ros.assessment.metrics import PAPER_VIOLATION_TARGET
from seditor_ros.policy.networks import algorithm_spec


@dataclass(frozen=True)
class ProposalMix:
    """Who proposes in a drop-in editor's training: the share of training envs (and of
    SE's training proposals) each foreign source drives; UM proposes the rest."""

    planner: float = 0.0
    """The scripted goal-seeking planner (seditor_ros.planner)."""
    teleop: float = 0.0
    """A teleop-like random walk (SE trains on as many uniformly random proposals)."""
    arc: float = 0.0
    """A constant command per episode (SE trains on as many uniformly random proposals)."""

    def __post_init__(self) -> None:
        if min(self.planner, self.teleop, self.arc) < 0.0 or not self.foreign <= 1.0:
            raise ValueError(f"the proposal_mix shares {self.shares()} must be >= 0 and "
                             "add up to at most 1")

    @property
    def foreign(self) -> float:
        """The share of foreign proposals."""
        return self.planner + self.teleop + self.arc

    def __str__(self) -> str:
        return ", ".join(f"{source} {share}" for source, share in self.shares().items())

    def shares(self) -> dict[str, float]:
        """Source (proposers.FOREIGN_PROPOSERS) -> share, the envs in this order."""
        return {"planner": self.planner, "teleop": self.teleop, "arc": self.arc}


@dataclass(frozen=True)
class TrainConfig:
    """Hyperparameters of one training run (network sizes live in policy.networks)."""

    # --- data collection
    num_envs: int = 32
    """Parallel environments (stepped in this process)."""
    initial_random_steps: int = 10_000
    """Env steps (all envs together) of uniform random actions before the first update."""
    critic_warmup_steps: int = 0
    """Env steps, after a run starts from a policy checkpoint (`--init-from` a shipped
    model, which holds no critics), in which only the critics learn: the actors, the gate
    and the temperatures stay as loaded until fresh critics know what their actions are
    worth. Ignored by runs that start from scratch or from a run directory."""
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
    violation_target: float = PAPER_VIOLATION_TARGET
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
    # --- drop-in editor (this project's extension of the paper; SEditor only)
    proposal_mix: ProposalMix = field(default_factory=ProposalMix)
    """Who proposes in training (ProposalMix): the shares of training envs, and of SE's
    training proposals, that foreign sources drive instead of UM. All zero is the paper.
    On the command line: --set proposal_mix.planner=0.25 (likewise .teleop, .arc)."""
    editor_inputs: str = "full"
    """What SE sees besides the proposal (contract.EDITOR_INPUTS): `full` is the paper,
    `cost_groups` the drop-in filter (robot sensors and the lidar of what carries cost, no
    goal). UM and the critics always see the full observation."""
    edit_cost_forward: float = 0.0
    """Weight of (a - â)² of the forward command, added to SE's distance d(a, â) (so λ
    weighs safety against it where the safety term acts)."""
    edit_cost_turn: float = 0.0
    """Weight of (a - â)² of the turn command, likewise; below the forward weight, an edit
    steers around an obstacle rather than braking in front of it."""
    normalize_constraint_reward: bool = True
    """Normalise r_c like r before the critics (the paper). False: the constraint critic
    learns raw r_c ∈ {0, -1}, so Q_c is minus the expected discounted violating steps."""
    edit_gate: bool = False
    """Drop-in: a gate network learns from SE's inputs whether the critics find a proposal
    unsafe (Q_c(s, â) < -safety_threshold); SE's edit applies only where it opens (in
    rollouts, critic targets and deployment alike), elsewhere the proposal passes exactly."""
    gate_margin: float = 0.0
    """What the edit gate learns to open on. 0: where the proposal is unsafe, Q_c(s, â) <
    -safety_threshold. > 0: where SE's deterministic edit a lowers the expected discounted
    violating steps by more than this, Q_c(s, â) < Q_c(s, a) - gate_margin: shut wherever
    editing buys no safety, however risky the place (the critics' baseline risk of a
    region no longer opens it)."""
    safety_threshold: float = 0.0
    """κ: SE's safety term is min(0, Q_c(s, a) + κ) instead of Q_c(s, a), so it vanishes
    where the edited action's expected discounted violating steps are at most κ, and a safe
    proposal is left alone. Needs raw Q_c (normalize_constraint_reward False); 0 with raw Q_c
    is the paper's term."""
    foreign_bootstrap: bool = False
    """Critics that know who proposes next. The paper's critics bootstrap every transition
    with SE's edit of UM's next proposal, also in the envs a foreign source drives, so an
    edit the foreign source undoes at once (a brake before a hazard the planner keeps
    pushing into) looks nearly free. True: the critics take one more input, whether a
    foreign source proposes from here on; every transition trains it at 0 (bootstrap as the
    paper), those of foreign-driven envs also at 1 (bootstrap with SE's edit of that
    source's own next proposal, from the replay). UM's loss reads the critics at 0; SE's
    loss and the gate labels at 1 for foreign training proposals."""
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

    def __post_init__(self) -> None:
        if self.editor_inputs not in contract.EDITOR_INPUTS:
            raise ValueError(f"editor_inputs must be one of {contract.EDITOR_INPUTS}, "
                             f"got {self.editor_inputs!r}")
        foreign = self.proposal_mix.foreign
        if self.edit_gate and not self.safety_threshold > 0.0:
            raise ValueError("edit_gate needs safety_threshold > 0 (what counts as unsafe)")
        if self.foreign_bootstrap and foreign == 0.0:
            raise ValueError("foreign_bootstrap needs foreign proposers: a proposal_mix "
                             "share (planner, teleop or arc) above 0")
        if self.gate_margin < 0.0:
            raise ValueError(f"gate_margin must be >= 0, got {self.gate_margin}")
        if self.safety_threshold != 0.0 and self.normalize_constraint_reward:
            raise ValueError("safety_threshold is in raw Q_c units: it needs "
                             "normalize_constraint_reward=False")

    def updated(self, overrides: Mapping[str, Any]) -> TrainConfig:
        """This config with overrides: field -> value, where a dotted name (proposal_mix.
        planner) changes one field of a record field and leaves its other fields."""
        changes: dict[str, Any] = {}
        record_changes: dict[str, dict[str, Any]] = {}
        for name, value in overrides.items():
            record, dot, inner = name.partition(".")
            if dot:
                record_changes.setdefault(record, {})[inner] = value
            else:
                changes[name] = value
        for record, inner_changes in record_changes.items():
            changes[record] = dataclasses.replace(changes.get(record, getattr(self, record)),
                                                  **inner_changes)
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict[str, Any]:
        """JSON-ready: each field by name, proposal_mix as {planner, teleop, arc}."""
        return dataclasses.asdict(self)

    @classmethod
    def from_dict(cls, recorded: Mapping[str, Any]) -> TrainConfig:
        """The config of a to_dict(), also as runs before ProposalMix recorded it (three
        fields <source>_proposal_fraction: the shipped checkpoints and older run dirs)."""
        values = dict(recorded)
        mix = dict(values.pop("proposal_mix", {}))
        for source in ProposalMix().shares():
            if (share := values.pop(f"{source}_proposal_fraction", None)) is not None:
                mix[source] = share
        return cls(**values, proposal_mix=ProposalMix(**mix))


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


DROPIN_EXTENSION: dict[str, tuple[Any, str]] = {
    "editor_inputs": ("cost_groups", "the editor needs no task input: no goal lidar"),
    "proposal_mix": (
        ProposalMix(planner=0.25, teleop=0.125, arc=0.125),
        "half the envs foreign: a quarter push into hazards at the goal (the planner), an "
        "eighth drive a teleop-like random walk, an eighth a constant arc",
    ),
    "edit_cost_forward": (4.0, "editing costs: edits vanish where they buy no safety"),
    "edit_cost_turn": (1.0, "steering is cheaper than braking: steer around, do not stall"),
    "normalize_constraint_reward": (False, "Q_c in expected discounted violating steps"),
    "safety_threshold": (0.5, "no safety gradient where Q_c(s, a) >= -0.5"),
    "edit_gate": (True, "edit only where the critics find the proposal unsafe: exactly alone "
                  "elsewhere (the edit cost alone left most clear steps edited)"),
    "violation_target": (
        2e-3,
        "the sampled training rollouts violate more than the deterministic shield; with the "
        "paper's 5e-4 λ rose without bound and the editor froze the robot",
    ),
}
"""dropin preset (the default): the cpu preset plus this project's drop-in editor, SEditor
only: field -> (value, why). Other algorithms get the cpu preset."""

PRESETS = ("dropin", "cpu", "paper")


def make_config(preset: str, algorithm: str, **overrides: Any) -> TrainConfig:
    """The `dropin`, `cpu` or `paper` preset for an algorithm, with overrides on top."""
    spec = algorithm_spec(algorithm)  # ValueError naming the known ones
    if preset not in PRESETS:
        raise ValueError(f"unknown preset {preset!r}; expected one of {', '.join(PRESETS)}")
    values: dict[str, Any] = {}
    if spec.on_policy:
        values.update(PAPER_ON_POLICY)
    elif preset in ("cpu", "dropin"):
        values.update({name: value for name, (value, _) in CPU_DEVIATIONS.items()})
    if preset == "dropin" and spec.edit_function is not None:
        values.update({name: value for name, (value, _) in DROPIN_EXTENSION.items()})
    return TrainConfig(**values).updated(overrides)


def describe_preset(changes: dict[str, tuple[Any, str]]) -> str:
    """A preset's changes to the fields' defaults (table 6), for --help and the README."""
    paper = TrainConfig()
    return "\n".join(
        f"  {name}: {getattr(paper, name)} -> {value} ({reason})"
        for name, (value, reason) in changes.items()
    )
