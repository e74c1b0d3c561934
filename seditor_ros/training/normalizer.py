"""Running mean / std reward normaliser, one statistic per reward dimension."""

from __future__ import annotations

import torch


class RewardNormalizer:
    """(r - mean) / std per reward dimension, clipped to ±clip; exact running statistics
    over every reward seen so far (Chan et al.'s parallel mean/variance update)."""

    def __init__(self, num_dims: int, clip: float = 10.0, epsilon: float = 1e-8) -> None:
        self.clip = clip
        self.epsilon = epsilon
        self.count = torch.zeros((), dtype=torch.float64)
        self.mean = torch.zeros(num_dims, dtype=torch.float64)
        self.m2 = torch.zeros(num_dims, dtype=torch.float64)
        """Sum of squared deviations from the mean."""

    def update(self, rewards: torch.Tensor) -> None:
        """Add a batch of rewards, shape (..., num_dims)."""
        batch = rewards.reshape(-1, self.mean.shape[0]).to(torch.float64)
        batch_count = batch.shape[0]
        if batch_count == 0:
            return
        batch_mean = batch.mean(0)
        batch_m2 = ((batch - batch_mean) ** 2).sum(0)
        total = self.count + batch_count
        delta = batch_mean - self.mean
        self.mean = self.mean + delta * batch_count / total
        self.m2 = self.m2 + batch_m2 + delta**2 * self.count * batch_count / total
        self.count = total

    @property
    def std(self) -> torch.Tensor:
        variance = self.m2 / self.count.clamp(min=1.0)
        return torch.sqrt(variance + self.epsilon)

    def normalize(self, rewards: torch.Tensor) -> torch.Tensor:
        normalized = (rewards - self.mean.to(rewards.dtype)) / self.std.to(rewards.dtype)
        return normalized.clamp(-self.clip, self.clip)

    def state_dict(self) -> dict[str, torch.Tensor]:
        return {"count": self.count, "mean": self.mean, "m2": self.m2}

    def load_state_dict(self, state: dict[str, torch.Tensor]) -> None:
        self.count, self.mean, self.m2 = (state[key].clone() for key in ("count", "mean", "m2"))
