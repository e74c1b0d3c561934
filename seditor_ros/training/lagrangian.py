"""Learned scalar coefficients: the softplus Lagrange multiplier and SAC temperatures."""

from __future__ import annotations

import math

import torch
from torch import nn


def inverse_softplus(value: float) -> float:
    return math.log(math.expm1(value))


class Lagrangian(nn.Module):
    """λ = softplus(λ0). Once per iteration, minimise mean((r_c - thr) · softplus(λ0)) over
    the latest rollout with thr = -c, so λ rises while violations per step exceed c."""

    def __init__(self, violation_target: float, initial_lambda: float, learning_rate: float):
        super().__init__()
        self.threshold = -violation_target
        self.raw = nn.Parameter(torch.tensor(inverse_softplus(initial_lambda)))
        self.optimizer = torch.optim.Adam([self.raw], lr=learning_rate)

    @property
    def value(self) -> torch.Tensor:
        """λ, detached (the policies treat it as a constant)."""
        return nn.functional.softplus(self.raw).detach()

    def update(self, raw_constraint_rewards: torch.Tensor) -> float:
        """One Adam step on the rollout's raw r_c ∈ {0, -1}; returns the new λ."""
        loss = ((raw_constraint_rewards - self.threshold) * nn.functional.softplus(self.raw)).mean()
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        return float(self.value)


class EntropyTemperature(nn.Module):
    """SAC's automatic temperature α = exp(log α), tuned towards a target entropy."""

    def __init__(self, target_entropy: float, initial_alpha: float, learning_rate: float):
        super().__init__()
        self.target_entropy = target_entropy
        self.log_alpha = nn.Parameter(torch.tensor(math.log(initial_alpha)))
        self.optimizer = torch.optim.Adam([self.log_alpha], lr=learning_rate)

    @property
    def value(self) -> torch.Tensor:
        return self.log_alpha.exp().detach()

    def update(self, log_prob: torch.Tensor, mask: torch.Tensor) -> float:
        """α rises while the policy's entropy (-log_prob) is below the target."""
        entropy_gap = (log_prob.detach() + self.target_entropy) * mask
        loss = -(self.log_alpha * entropy_gap).sum() / mask.sum().clamp(min=1.0)
        self.optimizer.zero_grad()
        loss.backward()
        self.optimizer.step()
        return float(self.value)
