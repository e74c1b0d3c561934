"""A noisy lidar for the shield only (the proposer keeps the clean one): what a real scanner
adds that the world does not, to measure a shield under it (never to train on it).

Each ray's distance gets Gaussian noise of `sigma` + `proportional` x the distance, and a
share `dropout` of the rays returns nothing (reading 0, REP 117's +inf). A frame is made
noisy once, when it is the newest, and keeps that noise as it ages through the frame stack,
as a real scan does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from seditor_ros import contract


@dataclass(frozen=True)
class LidarNoise:
    """The noise levels (the hybrid shield's issue: 2 cm + 1 % of the range, 5 % dropped)."""

    sigma: float = 0.02
    """m of range noise at every distance."""
    proportional: float = 0.01
    """Range noise per metre of range."""
    dropout: float = 0.05
    """Share of rays that return nothing."""


class NoisyShieldInput:
    """Stacked observations (N, D) of `layout` with the lidar of what costs made noisy in
    each newest frame; episode starts restart a row's stack as contract.FrameStack does."""

    def __init__(self, layout: contract.TaskLayout, noise: LidarNoise, seed: int) -> None:
        self.layout = layout
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.stacked: np.ndarray | None = None

    def __call__(self, observations: np.ndarray, episode_start: np.ndarray) -> np.ndarray:
        frame_dim = self.layout.frame_dim
        newest = self._noisy(observations[:, -frame_dim:])
        if self.stacked is None:
            self.stacked = np.tile(newest, self.layout.frame_stack)
        else:
            self.stacked = np.concatenate([self.stacked[:, frame_dim:], newest], axis=1)
        self.stacked[episode_start] = np.tile(newest[episode_start], self.layout.frame_stack)
        return self.stacked.copy()

    def _noisy(self, frames: np.ndarray) -> np.ndarray:
        frames = frames.copy()
        columns = self.layout.obstacle_columns
        readings = frames[:, columns].astype(np.float64)
        hit = readings > 0.0
        distance = contract.distances_from_lidar(np.where(hit, np.minimum(readings, 1.0), 1.0))
        spread = self.noise.sigma + self.noise.proportional * distance
        noisy = np.maximum(distance + spread * self.rng.standard_normal(distance.shape), 0.0)
        dropped = self.rng.random(distance.shape) < self.noise.dropout
        frames[:, columns] = np.where(hit & ~dropped, np.exp(-noisy), 0.0)
        return frames
