"""The shield's noisy lidar: the levels asked for, only on the lidar of what costs, each
frame's noise kept as it ages through the stack, restarted with an episode."""

import numpy as np

from seditor_ros import contract
from seditor_ros.assessment.lidar_noise import LidarNoise, NoisyShieldInput

LAYOUT = contract.layout_for_task("PointGoal1")


def frames_at(distance: float, count: int) -> np.ndarray:
    """(count, D) stacked observations whose every cost-group ray sees `distance`."""
    frame = np.zeros(LAYOUT.frame_dim, dtype=np.float32)
    frame[LAYOUT.obstacle_columns] = np.exp(-distance)
    frame[: 3] = 0.5  # a sensor reading, never noisy
    return np.tile(np.tile(frame, LAYOUT.frame_stack), (count, 1))


def test_range_noise_and_dropout_are_the_levels_asked_for_on_the_cost_lidar_only() -> None:
    noisy = NoisyShieldInput(LAYOUT, LidarNoise(), seed=0)
    clean = frames_at(2.0, 50)
    seen = noisy(clean, np.ones(50, dtype=bool))[:, -LAYOUT.frame_dim:]
    readings = seen[:, LAYOUT.obstacle_columns]
    dropped = readings == 0.0
    assert 0.04 < dropped.mean() < 0.06
    distances = -np.log(readings[~dropped].astype(np.float64))
    assert abs(distances.mean() - 2.0) < 0.005
    assert abs(distances.std() - (0.02 + 0.01 * 2.0)) < 0.003  # 2 cm + 1 % of 2 m
    others = np.setdiff1d(np.arange(LAYOUT.frame_dim), LAYOUT.obstacle_columns)
    assert np.array_equal(seen[:, others], clean[:, -LAYOUT.frame_dim:][:, others])


def test_a_frame_keeps_its_noise_as_it_ages_and_an_episode_start_restarts_the_stack() -> None:
    noisy = NoisyShieldInput(LAYOUT, LidarNoise(), seed=1)
    dim = LAYOUT.frame_dim
    first = noisy(frames_at(1.0, 2), np.ones(2, dtype=bool))
    assert np.array_equal(first[:, :dim], first[:, -dim:])  # the first frame fills the stack
    second = noisy(frames_at(1.0, 2), np.array([False, True]))
    assert np.array_equal(second[0, -2 * dim : -dim], first[0, -dim:])  # aged, same noise
    assert not np.array_equal(second[0, -dim:], first[0, -dim:])  # a new frame, new noise
    assert np.array_equal(second[1, :dim], second[1, -dim:])  # row 1 restarted
