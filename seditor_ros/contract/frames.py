"""The frame stack (the same class in the trainer's env pool and in the nodes) and what the
editor may see."""

from __future__ import annotations

from typing import Any

import numpy as np

FRAME_STACK = 4
"""Frames the agent stacks (oldest first); the first frame is repeated after a reset."""

EDITOR_INPUTS = ("cost_groups", "full")
"""What the safety editor sees besides the proposal: `cost_groups` (the drop-in filter: robot
sensors and COST_GROUPS lidar, no task input such as the goal) or `full` (the paper's editor:
the whole observation)."""


class FrameStack:
    """The last `num_frames` frames, oldest first, concatenated; works on (D,) or (N, D).

    After `reset` the first frame fills every slot. For vector envs, `reset_rows`
    restarts chosen rows only (episodes that just ended).
    """

    def __init__(self, num_frames: int = FRAME_STACK) -> None:
        self.num_frames = num_frames
        self._frames: np.ndarray | None = None

    def reset(self, frame: np.ndarray) -> np.ndarray:
        frame = np.asarray(frame, dtype=np.float32)
        self._frames = np.repeat(frame[..., None, :], self.num_frames, axis=-2)
        return self.stacked()

    def push(self, frame: np.ndarray) -> np.ndarray:
        if self._frames is None:
            return self.reset(frame)
        self._frames = np.roll(self._frames, -1, axis=-2)
        self._frames[..., -1, :] = frame
        return self.stacked()

    def reset_rows(self, rows: np.ndarray, frames: np.ndarray) -> np.ndarray:
        """Restart the stack of the rows where `rows` is True with their new first frames."""
        assert self._frames is not None and self._frames.ndim == 3
        self._frames[rows] = np.asarray(frames, dtype=np.float32)[rows][:, None, :]
        return self.stacked()

    def stacked(self) -> np.ndarray:
        assert self._frames is not None
        return self._frames.reshape(*self._frames.shape[:-2], -1).copy()

    @property
    def ready(self) -> bool:
        return self._frames is not None


def mismatches(expected: dict[str, Any], recorded: dict[str, Any]) -> list[str]:
    """Human-readable differences between a layout's dict and a recorded one ([] if equal),
    key by key: what the nodes and tools say when they refuse a checkpoint."""
    return [f"{key}: checkpoint has {recorded.get(key)!r}, expected {value!r}"
            for key, value in expected.items() if recorded.get(key) != value]
