"""The escape-aware backstop on synthetic scans: it slows only motion that closes on an
obstacle, lets rotation in place and motion away through, lets the robot out of a hazard it
stands in, turns a robot it holds still away, predicts a sliding robot's path, guards only
what costs at the task's level; on the Jackal's rectangle as on a circle."""

import dataclasses
import math

import numpy as np
import pytest

from seditor_ros.contract import editor_layout, layout_for_task, sector_rays
from seditor_ros.rule_shield.backstop import (
    Backstop,
    BackstopParameters,
    default_backstop_parameters,
    response_poses,
)

POINT = editor_layout(layout_for_task("PointGoal1"), "cost_groups")
JACKAL = editor_layout(layout_for_task("Clutter1-jackal"), "cost_groups")
SETTINGS = dataclasses.replace(default_backstop_parameters("point"), hazard_margin=0.05,
                               time_before_collision=1.0)
"""POINT's response model with a 0.05 m margin and a 1 s horizon (the figures below)."""
POINT_GOAL1 = Backstop.for_task("PointGoal1", POINT, SETTINGS)


def point_observation(group: str = "hazards", rays: dict[int, float] | None = None,
                      velocity: tuple[float, float] = (0.0, 0.0)) -> np.ndarray:
    """A PointGoal1 drop-in observation (1, D): `rays` {ray index: distance} of `group`'s
    lidar (ray 0 straight ahead, counter-clockwise), the velocimeter's (forward, left)."""
    stacked = np.zeros((POINT.frame_stack, POINT.frame_dim), dtype=np.float32)
    for ray, distance in (rays or {}).items():
        stacked[-1, POINT.group_slice(group)][ray] = np.exp(-distance)
    stacked[-1, 3:5] = velocity  # after the accelerometer (contract._BASE_SENSORS)
    return stacked.reshape(1, -1)


def edit(backstop: Backstop, observation: np.ndarray,
         *commands: tuple[float, float]) -> np.ndarray:
    repeated = np.repeat(observation, len(commands), axis=0)
    return backstop(repeated, np.array(commands, dtype=np.float32))


def test_nothing_near_leaves_every_command_bit_for_bit() -> None:
    commands = np.random.default_rng(0).uniform(-1, 1, (5, 2)).astype(np.float32)
    empty = np.zeros((5, POINT.stacked_dim), dtype=np.float32)
    assert np.array_equal(POINT_GOAL1(empty, commands), commands)


def test_only_motion_that_closes_on_a_hazard_is_slowed() -> None:
    # POINT at rest, a hazard's wall 0.5 m ahead: full speed reaches it within 1 s.
    ahead = point_observation(rays={0: 0.5})
    forward, turn, back, slow = edit(POINT_GOAL1, ahead, (1.0, 0.05), (0.0, 1.0),
                                     (-1.0, 0.0), (0.2, 0.0))
    assert 0.0 < forward[0] < 1.0  # slowed, not stopped
    assert turn.tolist() == [0.0, 1.0]  # rotation in place
    assert back.tolist() == [-1.0, 0.0]  # moving away
    assert slow.tolist() == pytest.approx([0.2, 0.0])  # 0.2 m in 1 s stays 0.05 m clear


def test_a_robot_closer_than_the_margin_may_move_along_or_away_never_closer() -> None:
    # 0.01 m from the wall ahead (inside the 0.05 m margin), not inside the hazard.
    close = point_observation(rays={0: 0.01, 1: 0.015, 63: 0.015})
    closer, away = edit(POINT_GOAL1, close, (0.5, 0.0), (-0.5, 0.0))
    assert closer[0] == 0.0
    assert away.tolist() == [-0.5, 0.0]


def test_inside_a_hazard_any_straight_motion_leaves_and_is_let_through() -> None:
    # Standing in a hazard: every ray of the group hits its wall from within.
    inside = point_observation(rays={ray: 0.1 for ray in range(64)})
    commands = np.array([[1.0, 0.0], [-0.5, 0.2]], dtype=np.float32)
    assert np.array_equal(edit(POINT_GOAL1, inside, *commands), commands)


def test_a_robot_held_still_turns_away_from_what_holds_it() -> None:
    """Forward with no turn into a wall 0.03 m ahead, slightly to the left: the forward part
    is stopped, and the robot turns right (away) rather than stand there for good."""
    left_of_ahead = point_observation(rays={0: 0.04, 1: 0.03})
    (held,) = edit(POINT_GOAL1, left_of_ahead, (0.8, 0.0))
    assert held[0] == 0.0 and held[1] == -1.0
    (reversing,) = edit(POINT_GOAL1, point_observation(rays={32: 0.04, 33: 0.03}), (-0.8, 0.0))
    assert reversing[0] == 0.0 and reversing[1] == -1.0  # behind-right of its back: mirrored


def test_a_sliding_robot_is_slowed_where_the_held_twist_would_pass() -> None:
    """POINT keeps its sideways velocity (it slides like a puck): drifting left at 0.8 m/s
    towards a hazard 0.3 m to the left (about 0.35 m of drift within 1 s), a slow forward
    command closes on it."""
    left = point_observation(rays={15: 0.3, 16: 0.3, 17: 0.3}, velocity=(0.0, 0.8))
    no_slip = dataclasses.replace(POINT_GOAL1.parameters, lateral_slip_time=0.0)
    assert edit(Backstop.for_task("PointGoal1", POINT, no_slip), left, (0.05, 0.0))[0, 0] == (
        pytest.approx(0.05))
    assert edit(POINT_GOAL1, left, (0.05, 0.0))[0, 0] < 0.05


def test_the_response_model_brakes_at_its_acceleration_and_builds_up_slip_in_turns() -> None:
    velocity = np.array([[1.0, 0.0]])
    braking = response_poses(velocity, np.zeros(1), np.zeros(1), 0.05, 20, 10.0, 0.0)
    # From 1 m/s at 10 m/s^2: 0.5, 0.0 after two steps of 0.05 s.
    assert braking[0, -1, 0] == pytest.approx(0.05 * 0.5)
    turning = response_poses(velocity, np.ones(1), np.full(1, 3.0), 0.05, 20, 10.0, 0.52)
    held = response_poses(velocity, np.ones(1), np.full(1, 3.0), 0.05, 20, 10.0, 0.0)
    # Turning left at speed, a puck slides out of the turn (to the right of the arc).
    assert np.hypot(*turning[0, -1, :2]) > np.hypot(*held[0, -1, :2])


def test_vases_are_guarded_only_where_they_cost() -> None:
    vase_ahead = point_observation("vases", rays={0: 0.3})
    level_1, level_2 = (Backstop.for_task(task, POINT, SETTINGS)
                        for task in ("PointGoal1", "PointGoal2"))
    assert edit(level_1, vase_ahead, (1.0, 0.0)).tolist() == [[1.0, 0.0]]
    assert edit(level_2, vase_ahead, (1.0, 0.0))[0, 0] < 1.0


def test_buttons_are_not_guarded_one_of_them_is_the_goal() -> None:
    layout = editor_layout(layout_for_task("PointButton1"), "cost_groups")
    stacked = np.zeros((layout.frame_stack, layout.frame_dim), dtype=np.float32)
    stacked[-1, layout.group_slice("buttons")][0] = np.exp(-0.2)
    backstop = Backstop.for_task("PointButton1", layout)
    assert backstop(stacked.reshape(1, -1), np.array([[1.0, 0.0]])).tolist() == [[1.0, 0.0]]


def test_the_jackal_turns_in_place_beside_an_obstacle_and_drives_past_it() -> None:
    """0.2 m to the left of the Jackal's 0.33 m-wide body: a turn in place would sweep a
    corner into it, which the rule shield slows; the backstop never blocks a turn, and the
    rectangle's path straight ahead keeps clear of it."""
    lidar = JACKAL.profile.lidar
    seen = np.array([0.0, 0.2]) - JACKAL.lidar_origin
    ray = round((math.atan2(seen[1], seen[0]) - lidar.angle_min) / lidar.angle_increment)
    first, last = sector_rays(lidar.rays, JACKAL.sectors)
    sector = int(np.flatnonzero((first <= ray) & (ray <= last))[0])
    stacked = np.zeros((JACKAL.frame_stack, JACKAL.frame_dim), dtype=np.float32)
    stacked[-1, sector] = np.exp(-float(np.linalg.norm(seen)))
    backstop = Backstop.for_task("Clutter1-jackal", JACKAL)
    turn, ahead = edit(backstop, stacked.reshape(1, -1), (0.0, 0.5), (0.5, 0.0))
    assert turn.tolist() == [0.0, 0.5] and ahead.tolist() == [0.5, 0.0]


def test_the_defaults_come_from_the_yaml_and_a_profile_brakes_as_its_file_says(
        tmp_path) -> None:
    assert Backstop.for_task("PointGoal1", POINT).parameters == (
        default_backstop_parameters("point"))
    jackal = Backstop.for_task("Clutter1-jackal", JACKAL)
    assert jackal.parameters.max_linear_acceleration == (
        JACKAL.profile.max_linear_acceleration)
    wrong = tmp_path / "backstop.yaml"
    wrong.write_text("time_before_colision: 1.0\n")
    with pytest.raises(ValueError, match="time_before_colision"):
        default_backstop_parameters("point", wrong)
    with pytest.raises(ValueError, match="speed_step"):
        dataclasses.replace(POINT_GOAL1.parameters, speed_step=0.0)
    assert isinstance(POINT_GOAL1.parameters, BackstopParameters)
