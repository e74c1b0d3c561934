"""Pieces every algorithm shares: the critic ensemble, target updates, masking, freezing,
and the interface the trainer calls."""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import numpy as np
import torch
from torch import nn

from seditor_ros.policy.networks import CRITIC_HIDDEN, algorithm_spec

UTILITY, CONSTRAINT = 0, 1
"""Reward dimensions: utility r and constraint r_c."""

REPLICAS = 2
"""Twin critics per reward dimension; a value is the min over them."""


class EnsembleMLP(nn.Module):
    """`members` independent tanh MLPs, evaluated with one matmul per layer.

    Critic members are ordered (utility 1, utility 2, constraint 1, constraint 2). The
    first layer, whose input all members share, is one (input, members * width) matrix, so
    the input is never copied per member; later layers are batched (members, in, out).
    """

    def __init__(
        self, members: int, input_dim: int, hidden: Sequence[int] = CRITIC_HIDDEN
    ) -> None:
        super().__init__()
        self.members = members
        self.width = hidden[0]

        def uniform(fan_in: int, *shape: int) -> nn.Parameter:
            bound = 1.0 / math.sqrt(fan_in)  # nn.Linear's default initialisation
            return nn.Parameter(torch.empty(*shape).uniform_(-bound, bound))

        self.first_weight = uniform(input_dim, input_dim, members * hidden[0])
        self.first_bias = uniform(input_dim, members * hidden[0])
        dims = [*hidden, 1]
        layers = list(itertools.pairwise(dims))
        self.weights = nn.ParameterList(uniform(i, members, i, o) for i, o in layers)
        self.biases = nn.ParameterList(uniform(i, members, 1, o) for i, o in layers)

    def forward(self, inputs: torch.Tensor, members: slice = slice(None)) -> torch.Tensor:
        """inputs (N, input_dim), shared by all members -> outputs (members, N)."""
        chosen = range(self.members)[members]
        columns = slice(chosen.start * self.width, chosen.stop * self.width)
        hidden = torch.addmm(self.first_bias[columns], inputs, self.first_weight[:, columns])
        hidden = hidden.view(len(inputs), len(chosen), self.width).transpose(0, 1)
        hidden = torch.tanh(hidden.contiguous())
        *hidden_layers, (output_weight, output_bias) = zip(self.weights, self.biases, strict=True)
        for weight, bias in hidden_layers:
            hidden = torch.tanh(torch.baddbmm(bias[members], hidden, weight[members]))
        # The output layer is float32 even under a bfloat16 autocast: value differences
        # (the hinge, TD errors) need more than bfloat16's 3 significant digits.
        with torch.autocast("cpu", enabled=False):
            values = torch.baddbmm(output_bias[members], hidden.float(), output_weight[members])
        return values.squeeze(-1)


UTILITY_MEMBERS = slice(0, REPLICAS)


def min_over_replicas(values: torch.Tensor) -> torch.Tensor:
    """(dims * REPLICAS, N) -> (dims, N): the pessimistic value of each reward dimension."""
    return values.view(-1, REPLICAS, values.shape[-1]).min(dim=1).values


def soft_update(target: nn.Module, source: nn.Module, tau: float) -> None:
    """Polyak averaging: target <- (1 - τ) target + τ source."""
    with torch.no_grad():
        for target_param, param in zip(target.parameters(), source.parameters(), strict=True):
            target_param.lerp_(param, tau)


def masked_mean(values: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    return (values * mask).sum() / mask.sum().clamp(min=1.0)


@contextmanager
def frozen(*modules: nn.Module) -> Iterator[None]:
    """Gradients flow through these modules to their inputs but not into their parameters."""
    parameters = [param for module in modules for param in module.parameters()]
    for param in parameters:
        param.requires_grad_(False)
    try:
        yield
    finally:
        for param in parameters:
            param.requires_grad_(True)


def optimizer_step(optimizer: torch.optim.Optimizer, loss: torch.Tensor) -> None:
    optimizer.zero_grad(set_to_none=True)
    loss.backward()
    optimizer.step()


class Algorithm:
    """What the trainer needs from every algorithm (SB3-like: one interface).

    Subclasses build their modules, list everything `--resume` must restore in `_stateful`,
    and implement `update` and `policy_tensors` (and `act`, unless they have one `policy`).
    """

    name: str
    _stateful: dict[str, Any]
    """name -> module or optimizer (anything with state_dict / load_state_dict)."""

    @torch.no_grad()
    def act(
        self,
        observations: torch.Tensor,
        deterministic: bool = False,
        episode_start: np.ndarray | None = None,
    ) -> torch.Tensor:
        """Executed actions (N, 2) in [-1, 1] for stacked observations (N, D);
        `episode_start` marks the rows that begin an episode (for stateful proposers).
        This default is a one-policy algorithm's (`self.policy`); SEditor overrides it."""
        if deterministic:
            return self.policy.deterministic(observations)
        return self.policy.sample(observations)[0]

    @torch.no_grad()
    def explore(
        self, observations: torch.Tensor, episode_start: np.ndarray
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """A training rollout's (executed actions, proposals), both (N, 2): what the envs
        execute and what was proposed before any editing. One policy executes its proposal."""
        actions = self.act(observations, episode_start=episode_start)
        return actions, actions

    @property
    def on_policy(self) -> bool:
        return algorithm_spec(self.name).on_policy

    @property
    def constrained(self) -> bool:
        """Has a Lagrange multiplier (all but unconstrained SAC)."""
        return algorithm_spec(self.name).constrained

    def step_lagrangian(self, rollout_constraint_rewards: torch.Tensor) -> None:
        """Once per training iteration: λ on the latest rollout's raw r_c."""
        if self.constrained:
            self.lagrangian.update(rollout_constraint_rewards)

    def update(self, data: Any) -> dict[str, float]:
        """One gradient update on `data` (a replay batch, or a whole on-policy rollout)."""
        raise NotImplementedError

    def policy_tensors(self) -> dict[str, torch.Tensor]:
        """The shipped checkpoint's tensors, prefixed 'um.'/'se.' or 'policy.'."""
        raise NotImplementedError

    @property
    def lagrange_multiplier(self) -> float:
        return float(self.lagrangian.value)

    def state_dict(self) -> dict[str, Any]:
        return {name: part.state_dict() for name, part in self._stateful.items()}

    def load_state_dict(self, state: dict[str, Any]) -> None:
        """Weights and optimiser moments from `state`; learning rates stay this run's config.
        torch's Optimizer.load_state_dict takes the saved rates, which would silently undo
        a fork's `--set learning_rate=...`."""
        for name, part in self._stateful.items():
            is_optimizer = isinstance(part, torch.optim.Optimizer)
            configured_rates = [group["lr"] for group in part.param_groups] if is_optimizer else []
            part.load_state_dict(state[name])
            if is_optimizer:  # loading replaced the param groups: set the rates in the new ones
                for group, rate in zip(part.param_groups, configured_rates, strict=True):
                    group["lr"] = rate


def prefixed(prefix: str, module: nn.Module) -> dict[str, torch.Tensor]:
    return {f"{prefix}.{key}": value for key, value in module.state_dict().items()}
