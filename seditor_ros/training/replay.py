"""Replay buffer of single frames, sampled as frame-stacked sequences.

Storing stacked observations of 1.6 M transitions would take GBs, so each env has a ring
of time steps holding one frame each; a sample rebuilds the 4-frame stack from indices
(oldest first, the episode's first frame repeated, exactly like contract.FrameStack).

Each time step has a type: FIRST (first frame of an episode), MID, or LAST (the final
observation after the episode ended; it has no action, and the next stored step is the
FIRST of a new episode). A LAST step of a terminated (success) episode has no future;
one of a truncated episode does, so targets bootstrap from it. Sequences may cross an
episode end; the masks derived from the step types keep every target inside its episode.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

FIRST, MID, LAST = 0, 1, 2


@dataclass
class SequenceBatch:
    """B sequences of L time steps."""

    observations: torch.Tensor
    """(B, L, stacked_dim) float32."""
    actions: torch.Tensor
    """(B, L, action_dim): executed action of each step (zeros at LAST steps)."""
    proposals: torch.Tensor
    """(B, L, action_dim): what the proposer proposed at each step, before any shield
    edited it (the executed action for one-policy algorithms; zeros at LAST steps)."""
    rewards: torch.Tensor
    """(B, L, 2): (utility r, constraint r_c) of each step's transition (zeros at LAST)."""
    step_types: torch.Tensor
    """(B, L) int: FIRST, MID or LAST."""
    terminated: torch.Tensor
    """(B, L) bool: LAST step of an episode that terminated (no bootstrap)."""
    envs: torch.Tensor
    """(B,) int: the training env each sequence comes from."""

    def select(self, rows: torch.Tensor) -> SequenceBatch:
        """The sequences at `rows` (an index or a boolean mask over B)."""
        return SequenceBatch(**{field.name: getattr(self, field.name)[rows]
                                for field in fields(self)})

    @property
    def is_transition(self) -> torch.Tensor:
        """(B, L-1): positions 0..L-2 that are real transitions (their state is not LAST)."""
        return self.step_types[:, :-1] != LAST

    @property
    def next_is_last(self) -> torch.Tensor:
        """(B, L-1): the next state ends its episode."""
        return self.step_types[:, 1:] == LAST

    @property
    def next_continues(self) -> torch.Tensor:
        """(B, L-1) float: 0 where the next state is terminal, else 1."""
        return (~self.terminated[:, 1:]).float()


class SequenceReplayBuffer:
    def __init__(
        self,
        num_envs: int,
        capacity: int,
        frame_dim: int,
        frame_stack: int,
        action_dim: int = 2,
        reward_dims: int = 2,
    ) -> None:
        self.num_envs = num_envs
        # Per env ring; LAST steps take slots too, hence the small margin.
        self.capacity_per_env = max(capacity // num_envs, 64)
        self.frame_stack = frame_stack
        shape = (num_envs, self.capacity_per_env)
        self.frames = np.zeros((*shape, frame_dim), dtype=np.float32)
        self.actions = np.zeros((*shape, action_dim), dtype=np.float32)
        self.proposals = np.zeros((*shape, action_dim), dtype=np.float32)
        self.rewards = np.zeros((*shape, reward_dims), dtype=np.float32)
        self.step_types = np.zeros(shape, dtype=np.int8)
        self.terminated = np.zeros(shape, dtype=bool)
        self.episode_steps = np.zeros(shape, dtype=np.int64)
        """Steps since the episode's FIRST step (frame stacking stops there)."""
        self.written = np.zeros(num_envs, dtype=np.int64)
        """Time steps ever written per env (ring position = written % capacity)."""
        self._episode_step = np.zeros(num_envs, dtype=np.int64)
        self._envs = np.arange(num_envs)

    def _write(
        self, rows: np.ndarray, frames, actions, proposals, rewards, step_type, terminated
    ) -> None:
        slots = self.written[rows] % self.capacity_per_env
        self.frames[rows, slots] = frames
        self.actions[rows, slots] = actions
        self.proposals[rows, slots] = proposals
        self.rewards[rows, slots] = rewards
        self.step_types[rows, slots] = step_type
        self.terminated[rows, slots] = terminated
        self.episode_steps[rows, slots] = self._episode_step[rows]
        self.written[rows] += 1
        self._episode_step[rows] += 1

    def add(
        self,
        frames: np.ndarray,
        actions: np.ndarray,
        rewards: np.ndarray,
        terminated: np.ndarray,
        truncated: np.ndarray,
        final_frames: np.ndarray,
        proposals: np.ndarray | None = None,
    ) -> None:
        """One env step of every env: the frame acted on, the executed action, its rewards
        (E, 2), where the episode ended the final frame (rows of other envs are ignored),
        and the proposals the actions were edited from (None: the actions themselves)."""
        proposals = actions if proposals is None else proposals
        step_type = np.where(self._episode_step == 0, FIRST, MID)
        self._write(self._envs, frames, actions, proposals, rewards, step_type, False)
        ended = np.flatnonzero(np.asarray(terminated) | np.asarray(truncated))
        if ended.size:
            self._write(ended, final_frames[ended], 0.0, 0.0, 0.0, LAST,
                        np.asarray(terminated)[ended])
            self._episode_step[ended] = 0

    def num_starts(self, sequence_length: int) -> np.ndarray:
        """Per env, how many sequence starts are valid (whole sequence and stacks stored)."""
        stored = np.minimum(self.written, self.capacity_per_env)
        return np.maximum(stored - sequence_length - (self.frame_stack - 1) + 1, 0)

    def sample(
        self, batch_size: int, sequence_length: int, rng: np.random.Generator
    ) -> SequenceBatch:
        starts_per_env = self.num_starts(sequence_length)
        total = int(starts_per_env.sum())
        if total == 0:
            raise ValueError("replay buffer holds no complete sequence yet")
        # Uniform over all valid (env, start) pairs.
        choice = rng.integers(0, total, size=batch_size)
        cumulative = np.cumsum(starts_per_env)
        envs = np.searchsorted(cumulative, choice, side="right")
        offset = choice - (cumulative[envs] - starts_per_env[envs])
        oldest = self.written[envs] - np.minimum(self.written[envs], self.capacity_per_env)
        starts = oldest + (self.frame_stack - 1) + offset
        positions = starts[:, None] + np.arange(sequence_length)  # (B, L) absolute
        slots = positions % self.capacity_per_env
        env_rows = envs[:, None]
        # Frame j steps back, but never before the episode's first frame.
        back = np.arange(self.frame_stack - 1, -1, -1)  # oldest first
        episode_steps = self.episode_steps[env_rows, slots]
        frame_positions = positions[..., None] - np.minimum(back, episode_steps[..., None])
        frames = self.frames[env_rows[..., None], frame_positions % self.capacity_per_env]
        observations = frames.reshape(batch_size, sequence_length, -1)
        return SequenceBatch(
            observations=torch.from_numpy(observations),
            actions=torch.from_numpy(self.actions[env_rows, slots]),
            proposals=torch.from_numpy(self.proposals[env_rows, slots]),
            rewards=torch.from_numpy(self.rewards[env_rows, slots]),
            step_types=torch.from_numpy(self.step_types[env_rows, slots].astype(np.int64)),
            terminated=torch.from_numpy(self.terminated[env_rows, slots]),
            envs=torch.from_numpy(envs),
        )
