"""The escape-aware backstop on synthetic scans: it scales only motion that closes on an
obstacle, lets rotation in place and motion away through, and lets the robot out of an
obstacle it is already inside; on the Jackal's rectangle as on a circle."""

import math

import numpy as np
import pytest

from seditor_ros.contract import editor_layout, layout_for_task, sector_rays
from seditor_ros.rule_shield.backstop import backstop_actions

POINT = editor_layout(layout_for_task("PointGoal1"), "cost_groups")
JACKAL = editor_layout(layout_for_task("Clutter1-jackal"), "cost_groups")


def hazard_ahead(distance: float) -> np.ndarray:
    """A PointGoal1 drop-in observation (1, D): one hazard ray straight ahead."""
    stacked = np.zeros((POINT.frame_stack, POINT.frame_dim), dtype=np.float32)
    stacked[-1, POINT.group_slice("hazards")][0] = np.exp(-distance)
    return stacked.reshape(1, -1)


def backstop(layout, observation: np.ndarray, *commands: tuple[float, float]) -> np.ndarray:
    repeated = np.repeat(observation, len(commands), axis=0)
    return backstop_actions(layout, repeated, np.array(commands, dtype=np.float32))


def test_nothing_near_leaves_every_command_bit_for_bit() -> None:
    commands = np.random.default_rng(0).uniform(-1, 1, (5, 2)).astype(np.float32)
    empty = np.zeros((5, POINT.stacked_dim), dtype=np.float32)
    assert np.array_equal(backstop_actions(POINT, empty, commands), commands)


def test_only_motion_that_closes_on_an_obstacle_is_scaled() -> None:
    # POINT (footprint 0.17 m) at 1 m/s with a hazard 0.5 m ahead: within 1 s of driving.
    forward, turn, back, slow = backstop(POINT, hazard_ahead(0.5), (1.0, 0.2), (0.0, 1.0),
                                         (-1.0, 0.0), (0.1, 0.0))
    assert 0.0 < forward[0] < 1.0 and forward[1] == np.float32(0.2)  # the turn is kept
    assert turn.tolist() == [0.0, 1.0]  # rotation in place
    assert back.tolist() == [-1.0, 0.0]  # moving away
    assert slow.tolist() == pytest.approx([0.1, 0.0])  # 0.1 m in 1 s never reaches it


def test_inside_an_obstacle_only_leaving_is_let_through() -> None:
    # A hazard point 0.1 m ahead, inside POINT's 0.17 m footprint (it stands in the hazard).
    deeper, leaving, turning = backstop(POINT, hazard_ahead(0.1), (0.5, 0.0), (-0.5, 0.0),
                                        (0.0, -1.0))
    assert deeper.tolist() == [0.0, 0.0]
    assert leaving.tolist() == [-0.5, 0.0] and turning.tolist() == [0.0, -1.0]


def test_the_jackal_turns_in_place_beside_an_obstacle_and_drives_past_it() -> None:
    """0.2 m to the left of the Jackal's 0.33 m-wide body: a turn in place would sweep a
    corner into it, which the rule shield slows; the backstop never blocks a turn."""
    lidar = JACKAL.profile.lidar
    seen = np.array([0.0, 0.2]) - JACKAL.lidar_origin
    ray = round((math.atan2(seen[1], seen[0]) - lidar.angle_min) / lidar.angle_increment)
    first, last = sector_rays(lidar.rays, JACKAL.sectors)
    sector = int(np.flatnonzero((first <= ray) & (ray <= last))[0])
    stacked = np.zeros((JACKAL.frame_stack, JACKAL.frame_dim), dtype=np.float32)
    stacked[-1, sector] = np.exp(-float(np.linalg.norm(seen)))
    turn, ahead = backstop(JACKAL, stacked.reshape(1, -1), (0.0, 0.5), (0.5, 0.0))
    assert turn.tolist() == [0.0, 0.5] and ahead.tolist() == [0.5, 0.0]

