"""Torch modules shared by inference and training: tanh MLPs, the Beta policy, the editing
function, and which networks each algorithm has (so a checkpoint can be rebuilt from its
metadata alone)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import torch
from torch import nn
from torch.distributions import Beta

ACTION_DIM = 2
"""(forward, turn), normalized to [-1, 1] (see contract.action_to_velocity)."""

POLICY_HIDDEN = (256, 256, 256)
"""UM, SE and the single policies of SAC, SAC-Lag, PPO-Lag, FOCOPS (table 6)."""

ACTOR2X_HIDDEN = (360, 360, 360)
"""SAC-actor2x-Lag: about twice the parameters of POLICY_HIDDEN."""

CRITIC_HIDDEN = (256, 256, 256)
"""Every critic / value network (table 6)."""

MIN_CONCENTRATION = 1.0
"""Beta concentrations are softplus(.) + this, so the density is never U-shaped."""

BETA_HEAD_INIT_BIAS = math.log(math.e - 1.0)
"""softplus(0.5413) = 1, so with zero head weights every concentration starts at 2: Beta(2, 2)."""

EDIT_SCALE = 2.0
"""h(â, Δa) = clip(â + 2Δa): the factor 2 lets any target be reached from any proposal."""

@dataclass(frozen=True)
class AlgorithmSpec:
    """What every part of the project needs to know about one algorithm."""

    family: str
    """Which trainer class implements it: 'seditor', 'sac' or 'on_policy'
    (seditor_ros.training.algorithms)."""
    on_policy: bool
    constrained: bool
    """Has a Lagrange multiplier."""
    edit_function: str | None = None
    """UM + SE algorithms: 'additive' (h(â, Δa) = clip(â + 2Δa)) or 'overwrite' (a = Δa);
    None for one-policy algorithms."""
    hidden: tuple[int, ...] = POLICY_HIDDEN
    """Hidden sizes of the shipped policy (each of UM and SE, or the single policy)."""


ALGORITHM_SPECS: dict[str, AlgorithmSpec] = {
    "seditor": AlgorithmSpec("seditor", False, True, "additive"),
    "seditor-l2": AlgorithmSpec("seditor", False, True, "additive"),
    "seditor-overwrite": AlgorithmSpec("seditor", False, True, "overwrite"),
    "sac": AlgorithmSpec("sac", False, False),
    "sac-lag": AlgorithmSpec("sac", False, True),
    "sac-actor2x-lag": AlgorithmSpec("sac", False, True, hidden=ACTOR2X_HIDDEN),
    "ppo-lag": AlgorithmSpec("on_policy", True, True),
    "focops": AlgorithmSpec("on_policy", True, True),
}
"""The one registry of algorithms: name -> spec."""

ALGORITHMS: tuple[str, ...] = tuple(ALGORITHM_SPECS)
EDITOR_ALGORITHMS: tuple[str, ...] = tuple(
    name for name, spec in ALGORITHM_SPECS.items() if spec.edit_function is not None
)
"""The two-policy (UM + SE) algorithms."""


def algorithm_spec(name: str) -> AlgorithmSpec:
    if name not in ALGORITHM_SPECS:
        raise ValueError(f"unknown algorithm {name!r}; expected one of {', '.join(ALGORITHMS)}")
    return ALGORITHM_SPECS[name]


def mlp(input_dim: int, hidden: Sequence[int], output_dim: int) -> nn.Sequential:
    """tanh MLP (table 6: hidden activation tanh) with a linear output layer."""
    layers: list[nn.Module] = []
    for width in hidden:
        layers += [nn.Linear(input_dim, width), nn.Tanh()]
        input_dim = width
    layers.append(nn.Linear(input_dim, output_dim))
    return nn.Sequential(*layers)


class BetaPolicy(nn.Module):
    """MLP trunk + Beta head; actions live in [-1, 1] via y = 2x - 1, x ~ Beta(α, β)."""

    def __init__(
        self, input_dim: int, action_dim: int = ACTION_DIM, hidden: Sequence[int] = POLICY_HIDDEN
    ) -> None:
        super().__init__()
        self.input_dim = input_dim
        self.action_dim = action_dim
        self.hidden = tuple(hidden)
        self.trunk = mlp(input_dim, hidden[:-1], hidden[-1])
        self.head = nn.Linear(hidden[-1], 2 * action_dim)
        nn.init.zeros_(self.head.weight)
        nn.init.constant_(self.head.bias, BETA_HEAD_INIT_BIAS)

    def concentrations(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        hidden = torch.tanh(self.trunk(x))
        # The head is float32 even when the trainer runs the trunk under bfloat16 autocast.
        with torch.autocast("cpu", enabled=False):
            raw = self.head(hidden.float())
        concentration = nn.functional.softplus(raw) + MIN_CONCENTRATION
        return concentration[..., : self.action_dim], concentration[..., self.action_dim :]

    def distribution(self, x: torch.Tensor) -> Beta:
        """The Beta distribution on [0, 1] (per action dimension, not yet mapped to [-1, 1])."""
        return Beta(*self.concentrations(x))

    def sample(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Reparameterised sample y in [-1, 1] and log p(y) (summed over action dims)."""
        distribution = self.distribution(x)
        # rsample can return exactly 0 or 1 in float32, where log_prob is -inf/nan.
        unit = distribution.rsample().clamp(1e-6, 1.0 - 1e-6)
        return 2.0 * unit - 1.0, self.log_prob_unit(distribution, unit)

    def log_prob(self, x: torch.Tensor, action: torch.Tensor) -> torch.Tensor:
        """log p(action) for actions in [-1, 1], summed over action dims."""
        return self.action_log_prob(self.distribution(x), action)

    def action_log_prob(self, distribution: Beta, action: torch.Tensor) -> torch.Tensor:
        """log p(action) under an already computed distribution, action in [-1, 1]."""
        unit = ((action + 1.0) / 2.0).clamp(1e-6, 1.0 - 1e-6)
        return self.log_prob_unit(distribution, unit)

    def log_prob_unit(self, distribution: Beta, unit: torch.Tensor) -> torch.Tensor:
        # The change of variables y = 2x - 1 divides the density by 2 in every dimension.
        return distribution.log_prob(unit).sum(-1) - self.action_dim * math.log(2.0)

    def deterministic(self, x: torch.Tensor) -> torch.Tensor:
        """The mode of the Beta, (α-1)/(α+β-2), in [-1, 1].

        Concentrations are > 1, so the mode exists; if both round to exactly 1 in float32
        (a flat density, no mode) the mean 0.5 is used instead.
        """
        alpha, beta = self.concentrations(x)
        denominator = alpha + beta - 2.0
        flat = denominator <= 1e-6
        mode = torch.where(flat, 0.5, (alpha - 1.0) / torch.where(flat, 1.0, denominator))
        return 2.0 * mode - 1.0


GATE_HIDDEN = (256, 256)
"""The drop-in editor's gate: a smaller tanh MLP (it only classifies)."""

GATE_THRESHOLD = 0.5
"""Default probability of "unsafe" above which the gate opens (what training uses; a
shipped checkpoint may record another, chosen on screening seeds: `gate_threshold`)."""


def checked_gate_threshold(threshold: float) -> float:
    """`threshold` if it is a probability strictly between 0 and 1, else ValueError (the
    gate compares its logit with log(t / (1 - t)))."""
    if not 0.0 < threshold < 1.0:
        raise ValueError(f"gate threshold {threshold!r} is not a probability in (0, 1)")
    return threshold


class EditGate(nn.Module):
    """The drop-in editor's gate: the logit of "this proposal is unsafe" from what the
    editor sees and the proposal. SE's edit is applied where the logit is positive; elsewhere
    the proposal passes unchanged, so a safe proposal is left exactly alone."""

    def __init__(self, input_dim: int, hidden: Sequence[int] = GATE_HIDDEN) -> None:
        super().__init__()
        self.input_dim = input_dim
        self.hidden = tuple(hidden)
        self.net = mlp(input_dim, hidden, 1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Logits (N,)."""
        with torch.autocast("cpu", enabled=False):
            return self.net(x.float()).squeeze(-1)

    def opens(self, x: torch.Tensor, threshold: float = GATE_THRESHOLD) -> torch.Tensor:
        """(N,) bool: where SE's edit is applied (P(unsafe) above `threshold`)."""
        return self(x) > math.log(threshold / (1.0 - threshold))


def gated(proposal: torch.Tensor, edited: torch.Tensor, opens: torch.Tensor) -> torch.Tensor:
    """The edited action where the gate opens, the proposal itself elsewhere."""
    return torch.where(opens.unsqueeze(-1), edited, proposal)


def edit_action(proposal: torch.Tensor, delta: torch.Tensor) -> torch.Tensor:
    """SEditor's editing function h(â, Δa) = clip(â + 2Δa, -1, 1)."""
    return torch.clamp(proposal + EDIT_SCALE * delta, -1.0, 1.0)


def network_specs(
    algorithm: str,
    observation_dim: int,
    editor_observation_dim: int | None = None,
    edit_gate: bool = False,
) -> dict[str, dict[str, Any]]:
    """The networks an algorithm ships, by checkpoint prefix ('um', 'se', 'gate' or
    'policy'); SE (and its gate) see `editor_observation_dim` entries (default: the whole
    observation) and â."""
    spec = algorithm_spec(algorithm)
    if spec.edit_function is not None:
        editor_dim = observation_dim if editor_observation_dim is None else editor_observation_dim
        networks = {
            "um": {"input_dim": observation_dim, "hidden": list(spec.hidden)},
            "se": {"input_dim": editor_dim + ACTION_DIM, "hidden": list(spec.hidden)},
        }
        if edit_gate:
            networks["gate"] = {"input_dim": editor_dim + ACTION_DIM,
                                "hidden": list(GATE_HIDDEN), "kind": "gate"}
        return networks
    return {"policy": {"input_dim": observation_dim, "hidden": list(spec.hidden)}}


def build_network(spec: dict[str, Any]) -> nn.Module:
    """A BetaPolicy (or, kind 'gate', an EditGate) from one entry of network_specs (as
    stored in checkpoint metadata)."""
    if spec.get("kind") == "gate":
        return EditGate(int(spec["input_dim"]), tuple(spec["hidden"]))
    return BetaPolicy(
        int(spec["input_dim"]), int(spec.get("action_dim", ACTION_DIM)), tuple(spec["hidden"])
    )
