"""The scripted goal-seeking planner steers at the goal lidar's brightest bin."""

import numpy as np
import pytest

from seditor_ros.contract import FrameStack, layout_for_task
from seditor_ros.planner import goal_seeking_action

LAYOUT = layout_for_task("PointGoal1")


def frame_with_goal_at(bin_index: int | None, distance: float = 1.0) -> np.ndarray:
    frame = np.zeros(LAYOUT.frame_dim, dtype=np.float32)
    if bin_index is not None:
        frame[LAYOUT.group_slice("goal")][bin_index] = np.exp(-distance)
    return frame


def test_drives_straight_at_a_goal_ahead() -> None:
    forward, turn = goal_seeking_action(LAYOUT, frame_with_goal_at(0))
    assert forward == pytest.approx(1.0)
    assert turn == pytest.approx(0.0)


@pytest.mark.parametrize(("bin_index", "sign"), [(8, 1.0), (56, -1.0), (20, 1.0), (44, -1.0)])
def test_turns_towards_the_goal_side(bin_index: int, sign: float) -> None:
    forward, turn = goal_seeking_action(LAYOUT, frame_with_goal_at(bin_index))
    assert np.sign(turn) == sign
    assert forward < 1.0


def test_spins_in_place_without_a_goal_return() -> None:
    assert goal_seeking_action(LAYOUT, frame_with_goal_at(None)).tolist() == [0.0, 1.0]


def test_uses_the_newest_frame_of_a_stack_and_batches() -> None:
    stack = FrameStack()
    stack.reset(frame_with_goal_at(16))
    stacked = stack.push(frame_with_goal_at(0))
    assert goal_seeking_action(LAYOUT, stacked)[1] == pytest.approx(0.0)
    batch = np.stack([stacked, stacked])
    assert goal_seeking_action(LAYOUT, batch).shape == (2, 2)
