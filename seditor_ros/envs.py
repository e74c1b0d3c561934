"""N environments of one task (either family) stepped in this process, frame-stacked with
the contract's FrameStack (the same class the nodes use), resetting each episode as it ends."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seditor_ros import contract
from sim_bridge.world import make_world


@dataclass
class PoolStep:
    """What one step of every env produced."""

    frames: np.ndarray
    """(N, F) the single frames the actions were taken in."""
    rewards: np.ndarray
    """(N,) utility reward."""
    costs: np.ndarray
    """(N,) 1.0 on a violating step."""
    goal_distances: np.ndarray
    """(N,) m from the robot (PUSH: the box) to the goal after the action."""
    terminated: np.ndarray
    """(N,) bool: goal met."""
    truncated: np.ndarray
    """(N,) bool: step limit."""
    final_frames: np.ndarray
    """(N, F) the frame after the action (the final one where an episode ended)."""
    next_observations: np.ndarray
    """(N, D) the true next stacked observations (final ones where an episode ended)."""
    observations: np.ndarray
    """(N, D) the stacked observations to act on next (a new episode's where one ended)."""

    @property
    def done(self) -> np.ndarray:
        return self.terminated | self.truncated


class EnvPool:
    def __init__(self, task: str, num_envs: int) -> None:
        self.layout = contract.layout_for_task(task)
        self.envs = [make_world(task) for _ in range(num_envs)]
        self.stack = contract.FrameStack(self.layout.frame_stack)
        self.frames = np.zeros((num_envs, self.layout.frame_dim), dtype=np.float32)

    @property
    def num_envs(self) -> int:
        return len(self.envs)

    def reset(self, seed: int) -> np.ndarray:
        """Reset env i with seed + i (later episodes continue each env's own generator)."""
        self.frames = np.stack([env.reset(seed=seed + i)[0] for i, env in enumerate(self.envs)])
        return self.stack.reset(self.frames)

    def step(self, actions: np.ndarray) -> PoolStep:
        count = self.num_envs
        rewards = np.zeros(count, dtype=np.float32)
        costs = np.zeros(count, dtype=np.float32)
        goal_distances = np.zeros(count)
        terminated = np.zeros(count, dtype=bool)
        truncated = np.zeros(count, dtype=bool)
        final_frames = np.empty_like(self.frames)
        reset_frames = np.empty_like(self.frames)
        for i, env in enumerate(self.envs):
            frame, reward, terminated[i], truncated[i], info = env.step(actions[i])
            rewards[i], costs[i], goal_distances[i] = reward, info["cost"], info["goal_distance"]
            final_frames[i] = frame
            reset_frames[i] = env.reset()[0] if terminated[i] or truncated[i] else frame
        acted_on = self.frames
        next_observations = self.stack.push(final_frames)
        done = terminated | truncated
        observations = next_observations
        if done.any():
            observations = self.stack.reset_rows(done, reset_frames)
        self.frames = reset_frames
        return PoolStep(
            acted_on, rewards, costs, goal_distances, terminated, truncated, final_frames,
            next_observations, observations,
        )
