"""Multi-step targets: TD(λ) over replay sequences and GAE over on-policy rollouts."""

from __future__ import annotations

import torch


def td_lambda_targets(
    rewards: torch.Tensor,
    next_values: torch.Tensor,
    next_continues: torch.Tensor,
    next_is_last: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """λ-returns G_t for the transitions t = 0 .. L-1 of a sequence, along the last axis.

    rewards[t]: reward of transition t; next_values[t]: target value V(s_{t+1});
    next_continues[t]: 0 if s_{t+1} is terminal (success), else 1;
    next_is_last[t]: s_{t+1} ends its episode (terminal or truncated), so the λ-recursion
    stops there and G bootstraps from V(s_{t+1}) alone. Positions whose own state ends an
    episode are not transitions; their G is never read by a valid position (the caller
    masks them).

        G_t = r_t + γ c_{t+1} [(1-λ) V_{t+1} + λ G_{t+1}],   G_{t+1} := V_{t+1} at an
        episode end or past the sequence.
    """
    targets = torch.empty_like(rewards)
    following = next_values[..., -1]
    for t in range(rewards.shape[-1] - 1, -1, -1):
        value = next_values[..., t]
        following = torch.where(next_is_last[..., t], value, following)
        mixed = (1.0 - lam) * value + lam * following
        targets[..., t] = rewards[..., t] + gamma * next_continues[..., t] * mixed
        following = targets[..., t]
    return targets


def gae_advantages(
    rewards: torch.Tensor,
    values: torch.Tensor,
    next_values: torch.Tensor,
    terminated: torch.Tensor,
    done: torch.Tensor,
    gamma: float,
    lam: float,
) -> torch.Tensor:
    """Generalised advantage estimates over time (axis 0) of an on-policy rollout.

    next_values[t] = V(s_{t+1}) where s_{t+1} is the true next state (the final observation
    when the episode ended, so truncation bootstraps correctly); terminated stops the
    bootstrap, done (terminated or truncated) stops the recursion.
    """
    advantages = torch.zeros_like(rewards)
    following = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        delta = rewards[t] + gamma * (1.0 - terminated[t]) * next_values[t] - values[t]
        following = delta + gamma * lam * (1.0 - done[t]) * following
        advantages[t] = following
    return advantages
