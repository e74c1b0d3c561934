"""What the trainer feeds an algorithm's update, chosen once per run (as Stable-Baselines3
separates its off- and on-policy loops): a ReplayFeed samples sequences from a replay
buffer, a RolloutFeed hands over the iteration's own rollout. Both take the steps the envs
made (`add`, from `begin`, at the start of every iteration), say whether an update can
run (`ready`) and yield what it trains on (`batches`)."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from typing import Any

import numpy as np
import torch

from seditor_ros import contract
from seditor_ros.envs import PoolStep
from seditor_ros.training.algorithms import Rollout
from seditor_ros.training.config import TrainConfig
from seditor_ros.training.replay import SequenceBatch, SequenceReplayBuffer

Normalize = Callable[[torch.Tensor], torch.Tensor]
"""Rewards (..., 2) -> the rewards the critics learn (Trainer.normalized)."""


class ReplayFeed:
    """Off-policy: every step into a sequence replay buffer; each iteration's update draws
    `updates_per_iteration` batches of `batch_size` sequences from it."""

    def __init__(self, config: TrainConfig, layout: contract.ObservationLayout,
                 rng: np.random.Generator, normalize: Normalize) -> None:
        self.config, self.rng, self.normalize = config, rng, normalize
        self.replay = SequenceReplayBuffer(
            config.num_envs, config.replay_capacity, layout.frame_dim, layout.frame_stack
        )

    def begin(self) -> None:
        """A new iteration: the buffer keeps everything."""

    def add(self, observations: np.ndarray, actions: np.ndarray, proposals: np.ndarray,
            rewards: np.ndarray, step: PoolStep) -> None:
        self.replay.add(step.frames, actions, rewards, step.terminated, step.truncated,
                        step.final_frames, proposals)

    def ready(self) -> bool:
        """Some sequence can start in the buffer."""
        return bool(self.replay.num_starts(self.config.sequence_length).any())

    def batches(self) -> Iterator[SequenceBatch]:
        for _ in range(self.config.updates_per_iteration):
            batch = self.replay.sample(self.config.batch_size, self.config.sequence_length,
                                       self.rng)
            batch.rewards = self.normalize(batch.rewards)
            yield batch


class RolloutFeed:
    """On-policy: the iteration's steps, handed over once as one time-major rollout (the
    algorithm runs its epochs over it inside its update), then forgotten."""

    def __init__(self, normalize: Normalize) -> None:
        self.normalize = normalize
        self.steps: list[tuple[np.ndarray, np.ndarray, np.ndarray, PoolStep]] = []

    def begin(self) -> None:
        """A new iteration: steps of one that ended without an update are dropped."""
        self.steps = []

    def add(self, observations: np.ndarray, actions: np.ndarray, proposals: np.ndarray,
            rewards: np.ndarray, step: PoolStep) -> None:
        self.steps.append((observations, actions, rewards, step))

    def ready(self) -> bool:
        return True

    def batches(self) -> Iterator[Rollout]:
        yield self._rollout(self.steps)

    def _rollout(self, steps: list[tuple[np.ndarray, np.ndarray, np.ndarray, Any]]) -> Rollout:
        """Time-major rollout with rewards normalised by the current statistics."""
        def stacked(values: list[np.ndarray]) -> torch.Tensor:
            return torch.from_numpy(np.stack(values))

        rewards = stacked([rewards for _, _, rewards, _ in steps])
        return Rollout(
            observations=stacked([observations for observations, _, _, _ in steps]),
            next_observations=stacked([step.next_observations for *_, step in steps]),
            actions=stacked([actions for _, actions, _, _ in steps]),
            rewards=self.normalize(rewards),
            terminated=stacked([step.terminated for *_, step in steps]).float(),
            truncated=stacked([step.truncated for *_, step in steps]).float(),
        )
