"""SEditor (Yu, Xu, Zhang 2022): a utility maker (UM) proposes â, a safety editor (SE)
outputs Δa, the executed action is h(â, Δa) = clip(â + 2Δa). Variants: `seditor-l2`
(L2 action distance instead of the hinge on Q_u) and `seditor-overwrite` (a = Δa).

The drop-in editor (this project's extension, config "drop-in editor" fields) changes what
SE sees (no goal: `editor_inputs`), whom it edits (foreign proposal sources in the rollouts
and in its loss), what it pays (an edit cost on |a - â|, and a safety term that vanishes
where the edited action is already safe enough) and where it may edit at all: a gate
classifier learns where the critics find the proposal unsafe, and elsewhere the proposal is
executed exactly as proposed. With `foreign_bootstrap` the critics also know whether a
foreign source proposes next, and learn what SE's edits are worth behind it.
"""

from __future__ import annotations

import copy

import numpy as np
import torch

from seditor_ros import contract
from seditor_ros.policy.networks import (
    ACTION_DIM,
    BetaPolicy,
    EditGate,
    algorithm_spec,
    edit_action,
    gated,
)
from seditor_ros.proposers import Proposer, proposers_for
from seditor_ros.training.algorithms.common import (
    CONSTRAINT,
    REPLICAS,
    UTILITY,
    UTILITY_MEMBERS,
    Algorithm,
    EnsembleMLP,
    frozen,
    masked_mean,
    min_over_replicas,
    optimizer_step,
    prefixed,
    soft_update,
)
from seditor_ros.training.config import TrainConfig
from seditor_ros.training.lagrangian import EntropyTemperature, Lagrangian
from seditor_ros.training.replay import SequenceBatch
from seditor_ros.training.returns import td_lambda_targets


def flat_transitions(
    batch: SequenceBatch,
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """The batch's transitions as rows (B * (L-1)): states, next states, executed actions
    and the mask of real transitions."""
    observation_dim = batch.observations.shape[-1]
    return (
        batch.observations[:, :-1].reshape(-1, observation_dim),
        batch.observations[:, 1:].reshape(-1, observation_dim),
        batch.actions[:, :-1].reshape(-1, ACTION_DIM),
        batch.is_transition.reshape(-1).float(),
    )


def hinge_distance(q_proposal: torch.Tensor, q_action: torch.Tensor) -> torch.Tensor:
    """d(a, â) = max(0, Q_u(s, â) - Q_u(s, a)): editing costs only when it lowers Q_u."""
    return torch.relu(q_proposal.detach() - q_action)


class SEditor(Algorithm):
    def __init__(
        self, name: str, layout: contract.TaskLayout, config: TrainConfig, seed: int = 0
    ) -> None:
        self.name = name
        self.config = config
        self.overwrite = algorithm_spec(name).edit_function == "overwrite"
        self.l2_distance = name == "seditor-l2"
        observation_dim = layout.stacked_dim
        editor_layout = contract.editor_layout(layout, config.editor_inputs)
        self.editor_columns = torch.from_numpy(contract.stacked_columns(layout, editor_layout))
        """Columns of the full stacked observation that SE sees (besides the proposal)."""
        self.edit_cost_weights = torch.tensor([config.edit_cost_forward, config.edit_cost_turn])
        self.um = BetaPolicy(observation_dim)
        self.se = BetaPolicy(editor_layout.stacked_dim + ACTION_DIM)
        foreign_input = 1 if config.foreign_bootstrap else 0
        self.critics = EnsembleMLP(2 * REPLICAS, observation_dim + ACTION_DIM + foreign_input)
        self.target_critics = copy.deepcopy(self.critics).requires_grad_(False)
        lr = config.learning_rate
        self.um_optimizer = torch.optim.Adam(self.um.parameters(), lr=lr)
        self.se_optimizer = torch.optim.Adam(self.se.parameters(), lr=lr)
        self.critic_optimizer = torch.optim.Adam(self.critics.parameters(), lr=lr)
        self.gate = EditGate(editor_layout.stacked_dim + ACTION_DIM) if config.edit_gate else None
        target_entropy = config.target_entropy_per_dim * ACTION_DIM
        self.um_alpha = EntropyTemperature(target_entropy, config.initial_alpha, lr)
        self.se_alpha = EntropyTemperature(target_entropy, config.initial_alpha, lr)
        self.lagrangian = Lagrangian(
            config.violation_target, config.initial_lambda, config.lambda_learning_rate
        )
        self._stateful = {
            "um": self.um, "se": self.se, "critics": self.critics,
            "target_critics": self.target_critics, "um_optimizer": self.um_optimizer,
            "se_optimizer": self.se_optimizer, "critic_optimizer": self.critic_optimizer,
            "um_alpha": self.um_alpha, "um_alpha_optimizer": self.um_alpha.optimizer,
            "se_alpha": self.se_alpha, "se_alpha_optimizer": self.se_alpha.optimizer,
            "lagrangian": self.lagrangian, "lagrangian_optimizer": self.lagrangian.optimizer,
        }
        if self.gate is not None:
            self.gate_optimizer = torch.optim.Adam(self.gate.parameters(), lr=lr)
            self._stateful.update(gate=self.gate, gate_optimizer=self.gate_optimizer)
        self.proposers: dict[str, Proposer] = {
            name: make(layout, seed) for name, make in proposers_for(layout).items()
        }
        """Foreign proposal sources of the training envs (and the planner of SE's loss)."""
        self.proposal_mix = config.proposal_mix
        foreign_rows = self.foreign_rows(config.num_envs).values()
        self.num_foreign_envs = max(rows.stop for rows in foreign_rows)
        """The training envs 0 .. num_foreign_envs - 1 are driven by foreign sources."""

    def edit(self, proposal: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
        return delta if self.overwrite else edit_action(proposal, delta)

    def executed(
        self, observations: torch.Tensor, proposal: torch.Tensor, delta: torch.Tensor
    ) -> torch.Tensor:
        """The action the shield executes: SE's edit, where the gate (if any) opens."""
        edited = self.edit(proposal, delta)
        if self.gate is None:
            return edited
        with torch.no_grad():
            opens = self.gate.opens(self.se_input(observations, proposal))
        return gated(proposal, edited, opens)

    def se_input(self, observations: torch.Tensor, proposals: torch.Tensor) -> torch.Tensor:
        """What SE sees: its columns of the observation, then the proposal."""
        return torch.cat([observations[:, self.editor_columns], proposals], -1)

    def critic_input(
        self, states: torch.Tensor, actions: torch.Tensor, foreign: bool | torch.Tensor = False
    ) -> torch.Tensor:
        """What the critics see: the full state, the action and, with foreign_bootstrap,
        whether a foreign source (not UM) proposes from here on (one flag or one per row)."""
        if not self.config.foreign_bootstrap:
            return torch.cat([states, actions], -1)
        flag = torch.as_tensor(foreign, dtype=states.dtype).expand(len(states))
        return torch.cat([states, actions, flag[:, None]], -1)

    def td_targets(
        self,
        batch: SequenceBatch,
        next_states: torch.Tensor,
        next_actions: torch.Tensor,
        foreign: bool,
    ) -> torch.Tensor:
        """(2, B * (L-1)) TD(λ) targets of the batch's transitions, bootstrapping with the
        target critics at (next_states, next_actions) (flat_transitions' rows) and the
        critics' foreign flag."""
        num_sequences, length = batch.step_types.shape
        next_values = min_over_replicas(
            self.target_critics(self.critic_input(next_states, next_actions, foreign))
        )
        return td_lambda_targets(
            rewards=batch.rewards[:, :-1].permute(2, 0, 1),  # (2, B, L-1)
            next_values=next_values.view(2, num_sequences, length - 1),
            next_continues=batch.next_continues,
            next_is_last=batch.next_is_last,
            gamma=self.config.gamma,
            lam=self.config.td_lambda,
        ).reshape(2, -1)

    def foreign_critic_rows(
        self, batch: SequenceBatch
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """The foreign-driven sequences of the batch as critic rows at foreign flag 1:
        (inputs, targets (2, N), mask), bootstrapping with SE's edit of the source's own
        next proposal. At an episode's end, where the source proposes nothing more, its
        current proposal stands in (a command persists)."""
        foreign = batch.select(batch.envs < self.num_foreign_envs)
        states, next_states, actions, mask = flat_transitions(foreign)
        if len(mask) == 0:  # a small batch can hold no foreign-driven sequence
            return self.critic_input(states, actions, True), states.new_zeros(2, 0), mask
        next_proposals = torch.where(
            foreign.next_is_last[..., None], foreign.proposals[:, :-1], foreign.proposals[:, 1:]
        ).reshape(-1, ACTION_DIM)
        with torch.no_grad():
            delta = self.se.sample(self.se_input(next_states, next_proposals))[0]
            next_actions = self.executed(next_states, next_proposals, delta)
            targets = self.td_targets(foreign, next_states, next_actions, foreign=True)
        return self.critic_input(states, actions, True), targets, mask

    def sample_actions(
        self, observations: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """(executed a, proposal â, log π_φ(â|s), log π_ψ(Δa|s, â)), reparameterised."""
        proposal, proposal_log_prob = self.um.sample(observations)
        delta, delta_log_prob = self.se.sample(self.se_input(observations, proposal))
        executed = self.executed(observations, proposal, delta)
        return executed, proposal, proposal_log_prob, delta_log_prob

    def foreign_rows(self, count: int) -> dict[str, slice]:
        """Which of `count` training envs each foreign source drives (the first ones)."""
        rows, start = {}, 0
        for name, fraction in self.proposal_mix.shares().items():
            stop = start + round(fraction * count)
            rows[name] = slice(start, stop)
            start = stop
        return rows

    @torch.no_grad()
    def act(
        self,
        observations: torch.Tensor,
        deterministic: bool = False,
        episode_start: np.ndarray | None = None,
    ) -> torch.Tensor:
        if deterministic:
            proposal = self.um.deterministic(observations)
            delta = self.se.deterministic(self.se_input(observations, proposal))
            return self.executed(observations, proposal, delta)
        if episode_start is None:
            episode_start = np.zeros(len(observations), dtype=bool)
        return self.explore(observations, episode_start)[0]

    @torch.no_grad()
    def explore(
        self, observations: torch.Tensor, episode_start: np.ndarray
    ) -> tuple[torch.Tensor, torch.Tensor]:
        # Training rollouts: the first envs take foreign proposals, edited by SE, so the
        # replay holds the states such proposal sources drive the robot into.
        proposal, _ = self.um.sample(observations)
        for name, rows in self.foreign_rows(len(observations)).items():
            if rows.stop > rows.start:
                foreign = self.proposers[name](observations[rows].numpy(), episode_start[rows])
                proposal[rows] = torch.from_numpy(foreign)
        delta, _ = self.se.sample(self.se_input(observations, proposal))
        return self.executed(observations, proposal, delta), proposal

    def se_training_proposals(
        self, states: torch.Tensor, um_proposals: torch.Tensor
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """SE's training proposals and which rows are foreign: UM's proposals, with shares
        replaced by the planner's and (for the teleop and arc shares) uniformly random ones,
        which any foreign command may be."""
        proposals = um_proposals.detach().clone()
        draw = torch.rand(len(states))
        planner = draw < self.proposal_mix.planner
        random = (draw >= self.proposal_mix.planner) & (draw < self.proposal_mix.foreign)
        if planner.any():
            starts = np.zeros(int(planner.sum()), dtype=bool)
            proposals[planner] = torch.from_numpy(
                self.proposers["planner"](states[planner].numpy(), starts)
            )
        proposals[random] = 2.0 * torch.rand(int(random.sum()), ACTION_DIM) - 1.0
        return proposals, planner | random

    def update(self, batch: SequenceBatch, critics_only: bool = False) -> dict[str, float]:
        """One gradient update of the four learners, in this order (each step's sampling
        draws from the same generator, so the order is part of the result); `critics_only`
        (a critic warm-up, see TrainConfig.critic_warmup_steps) stops after the critics."""
        states, next_states, actions, mask = flat_transitions(batch)
        metrics = self._update_critics(batch, states, next_states, actions, mask)
        if critics_only:
            return metrics
        um_metrics, proposal, proposal_log_prob = self._update_um(states, mask)
        se_metrics, proposal, foreign, delta_log_prob = self._update_se(states, proposal, mask)
        gate_metrics = self._update_gate(states, proposal, foreign, mask)
        return {
            **metrics, **um_metrics, **se_metrics, **gate_metrics,
            "alpha/um": self.um_alpha.update(proposal_log_prob, mask),
            "alpha/se": self.se_alpha.update(delta_log_prob, mask),
        }

    def _update_critics(
        self, batch: SequenceBatch, states: torch.Tensor, next_states: torch.Tensor,
        actions: torch.Tensor, mask: torch.Tensor,
    ) -> dict[str, float]:
        """TD(λ) targets; bootstrap with a fresh edited action of UM's proposal; no entropy
        term. foreign_bootstrap: the foreign-driven sequences train the critics a second
        time, at foreign flag 1, bootstrapping behind their own source."""
        with torch.no_grad():
            next_actions = self.sample_actions(next_states)[0]
            targets = self.td_targets(batch, next_states, next_actions, foreign=False)
        critic_inputs, critic_mask = self.critic_input(states, actions), mask
        if self.config.foreign_bootstrap:
            foreign_inputs, foreign_targets, foreign_mask = self.foreign_critic_rows(batch)
            critic_inputs = torch.cat([critic_inputs, foreign_inputs])
            targets = torch.cat([targets, foreign_targets], -1)
            critic_mask = torch.cat([mask, foreign_mask])
        q_values = self.critics(critic_inputs)  # (4, N)
        foreign_metrics = {}
        foreign_rows = slice(len(mask), None)  # empty without foreign_bootstrap
        if critic_mask[foreign_rows].sum() > 0:
            foreign_metrics = {"q/constraint_foreign": masked_mean(
                q_values[2, foreign_rows], critic_mask[foreign_rows]).item()}
        member_targets = targets.repeat_interleave(REPLICAS, dim=0)  # (4, N)
        critic_loss = masked_mean(((q_values - member_targets) ** 2).sum(0), critic_mask)
        optimizer_step(self.critic_optimizer, critic_loss)
        soft_update(self.target_critics, self.critics, self.config.target_update_rate)
        return {
            "loss/critic": critic_loss.item(), "lambda": self.lagrange_multiplier,
            "q/utility": masked_mean(q_values[0, :len(mask)], mask).item(),
            "q/constraint": masked_mean(q_values[2, :len(mask)], mask).item(),
            **foreign_metrics,
        }

    def _update_um(
        self, states: torch.Tensor, mask: torch.Tensor
    ) -> tuple[dict[str, float], torch.Tensor, torch.Tensor]:
        """UM maximises Q_u(s, h(â, Δa)) with Δa from the frozen SE (the gradient reaches â
        through both the additive path and SE's input), plus its entropy term. Returns the
        metrics, this iteration's proposals and their log-probabilities."""
        with frozen(self.se, self.critics):
            proposal, proposal_log_prob = self.um.sample(states)
            delta, _ = self.se.sample(self.se_input(states, proposal))
            edited = self.executed(states, proposal, delta)
            q_utility = self.critics(self.critic_input(states, edited), UTILITY_MEMBERS)
            q_utility = q_utility.min(0).values
            um_loss = masked_mean(self.um_alpha.value * proposal_log_prob - q_utility, mask)
        optimizer_step(self.um_optimizer, um_loss)
        return {"loss/um": um_loss.item()}, proposal, proposal_log_prob

    def _update_se(
        self, states: torch.Tensor, um_proposal: torch.Tensor, mask: torch.Tensor
    ) -> tuple[dict[str, float], torch.Tensor, torch.Tensor, torch.Tensor]:
        """SE maximises (-(d(a, â) + edit cost(a, â)) + λ·safety(s, a)) / (1 + λ), plus its
        entropy term, with â from the frozen UM (this iteration's proposals, detached) or,
        for shares of the rows, from the foreign sources. The paper: edit cost 0 and
        safety = Q_c(s, a). Drop-in: safety = min(0, Q_c(s, a) + κ), zero (no gradient)
        where the edited action is safe enough, so there only the distances act and a safe
        proposal stays as it is; where it is not, λ weighs safety against the edit. Critics
        are read behind the proposal's own source (foreign flag, if any). Returns the
        metrics, the proposals SE trained on, their foreign flags and Δa's log-probabilities."""
        config, lam = self.config, self.lagrange_multiplier
        proposal, foreign = self.se_training_proposals(states, um_proposal)
        with frozen(self.critics):
            delta, delta_log_prob = self.se.sample(self.se_input(states, proposal))
            edited = self.edit(proposal, delta)
            q_edited = min_over_replicas(self.critics(self.critic_input(states, edited, foreign)))
            if self.l2_distance:
                distance = ((edited - proposal) ** 2).mean(-1)
            else:
                with torch.no_grad():
                    q_proposal = self.critics(self.critic_input(states, proposal, foreign),
                                              UTILITY_MEMBERS)
                distance = hinge_distance(q_proposal.min(0).values, q_edited[UTILITY])
            edit_cost = ((edited - proposal) ** 2 * self.edit_cost_weights).sum(-1)
            safety = q_edited[CONSTRAINT]
            if not config.normalize_constraint_reward:
                safety = torch.clamp(safety + config.safety_threshold, max=0.0)
            objective = (-(distance + edit_cost) + lam * safety) / (1.0 + lam)
            se_loss = masked_mean(self.se_alpha.value * delta_log_prob - objective, mask)
        optimizer_step(self.se_optimizer, se_loss)
        metrics = {
            "loss/se": se_loss.item(),
            "edit/distance": masked_mean(distance, mask).item(),
            "edit/cost": masked_mean(edit_cost, mask).item(),
            "edit/unsafe_share": masked_mean((safety < 0).float(), mask).item(),
            "edit/abs_delta": masked_mean(delta.abs().mean(-1), mask).item(),
        }
        return metrics, proposal, foreign, delta_log_prob

    def _update_gate(
        self, states: torch.Tensor, proposal: torch.Tensor, foreign: torch.Tensor,
        mask: torch.Tensor,
    ) -> dict[str, float]:
        """The gate classifies from SE's inputs whether the critics find the proposal unsafe
        (gate_margin > 0: whether SE's edit makes it safer by more than the margin)."""
        if self.gate is None:
            return {}
        unsafe = self.gate_labels(states, proposal, foreign)
        logits = self.gate(self.se_input(states, proposal))
        gate_loss = masked_mean(
            torch.nn.functional.binary_cross_entropy_with_logits(logits, unsafe, reduction="none"),
            mask,
        )
        optimizer_step(self.gate_optimizer, gate_loss)
        opened = (logits > 0).float()
        return {
            "gate/loss": gate_loss.item(),
            "gate/unsafe_share": masked_mean(unsafe, mask).item(),
            "gate/open_share": masked_mean(opened, mask).item(),
            "gate/accuracy": masked_mean((opened == unsafe).float(), mask).item(),
        }

    @torch.no_grad()
    def gate_labels(
        self, states: torch.Tensor, proposals: torch.Tensor, foreign: torch.Tensor
    ) -> torch.Tensor:
        """1 where the gate should open, from the critics (see TrainConfig.gate_margin)."""
        def constraint_value(actions: torch.Tensor) -> torch.Tensor:
            inputs = self.critic_input(states, actions, foreign)
            return min_over_replicas(self.critics(inputs))[CONSTRAINT]

        q_proposal = constraint_value(proposals)
        if self.config.gate_margin == 0.0:
            return (q_proposal < -self.config.safety_threshold).float()
        # Open where editing helps: the proposal's risk against SE's own edit.
        edits = self.edit(proposals, self.se.deterministic(self.se_input(states, proposals)))
        return (q_proposal < constraint_value(edits) - self.config.gate_margin).float()

    def policy_modules(self) -> dict[str, torch.nn.Module]:
        """The shipped networks by checkpoint prefix (checkpoint.load_modules loads them:
        Trainer.from_policy)."""
        gate = {"gate": self.gate} if self.gate is not None else {}
        return {"um": self.um, "se": self.se, **gate}

    def policy_tensors(self) -> dict[str, torch.Tensor]:
        return {key: value for prefix, module in self.policy_modules().items()
                for key, value in prefixed(prefix, module).items()}
