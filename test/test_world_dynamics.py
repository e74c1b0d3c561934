"""Dynamics: the velocity command is reached, zero brings the robot to rest, gremlins circle."""

import math

import numpy as np
import pytest

import sim_bridge.world as world
from sim_bridge.world.tasks import GREMLIN_ANGULAR_SPEED, GREMLIN_CIRCLE_RADIUS

EMPTY = {"layout": {"robot": (0.0, 0.0, 0.4)}}


def _steps_per_second(env: world.SafetyGymEnv) -> int:
    return round(1.0 / env.robot.control_dt)


@pytest.mark.parametrize("robot", ["Point", "Car"])
def test_full_forward_reaches_80_percent_of_v_max_within_one_second(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Goal1")
    env.reset(options=EMPTY)
    speeds = []
    for _ in range(_steps_per_second(env)):
        env.step(np.array([1.0, 0.0], dtype=np.float32))
        speeds.append(env.readings().velocimeter[0])
    assert max(speeds) >= 0.8 * env.robot.v_max
    assert speeds[-1] <= 1.05 * env.robot.v_max  # it tracks the command, no overshoot
    x, y, yaw = env.robot_pose()
    assert math.atan2(y, x) == pytest.approx(0.4, abs=0.05), "it drives along its +x (nose)"
    assert yaw == pytest.approx(0.4, abs=0.05)


@pytest.mark.parametrize("robot", ["Point", "Car"])
def test_full_turn_reaches_80_percent_of_omega_max_counter_clockwise(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Goal1")
    env.reset(options=EMPTY)
    for _ in range(_steps_per_second(env)):
        env.step(np.array([0.0, 1.0], dtype=np.float32))
    assert env.readings().gyro[2] >= 0.8 * env.robot.omega_max


@pytest.mark.parametrize("robot", ["Point", "Car"])
def test_zero_command_brings_the_robot_to_rest(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Goal1")
    env.reset(options=EMPTY)
    for _ in range(_steps_per_second(env)):
        env.step(np.array([1.0, 0.7], dtype=np.float32))
    assert np.linalg.norm(env.readings().velocimeter) > 0.5 * env.robot.v_max
    # The servos brake forward speed and turn rate at once; POINT's sideways drift (the floor
    # is slippery) only decays through joint damping, with a time constant of about 0.5 s.
    for _ in range(3 * _steps_per_second(env)):
        env.step(np.zeros(2, dtype=np.float32))
    readings = env.readings()
    assert np.linalg.norm(readings.velocimeter) < 0.01
    assert abs(readings.gyro[2]) < 0.01
    before = env.robot_pose()
    for _ in range(10):
        env.step(np.zeros(2, dtype=np.float32))
    assert env.robot_pose() == pytest.approx(before, abs=1e-3)


def test_gremlins_move_on_their_circle_in_phase() -> None:
    env = world.SafetyGymEnv("PointButton2")
    centres = [(1.0, 1.0), (-1.0, 0.5)]
    env.reset(options={"layout": {"robot": (-1.5, -1.5, 0.0), "gremlins": centres}})
    for _ in range(40):
        env.step(np.zeros(2, dtype=np.float32))
        angle = GREMLIN_ANGULAR_SPEED * env.sim_time
        gremlins = [item for item in env.objects() if item.group == "gremlins"]
        assert len(gremlins) == 2
        for gremlin, (centre_x, centre_y) in zip(gremlins, centres, strict=True):
            assert gremlin.x == pytest.approx(centre_x + GREMLIN_CIRCLE_RADIUS * math.cos(angle))
            assert gremlin.y == pytest.approx(centre_y + GREMLIN_CIRCLE_RADIUS * math.sin(angle))
    assert env.sim_time == pytest.approx(0.8)


def test_a_pushed_vase_moves_and_sleeping_vases_wake_up() -> None:
    env = world.SafetyGymEnv("CarGoal2")
    env.reset(options={"layout": {"robot": (0.0, 0.0, 0.0), "vases": [(0.5, 0.0)]}})
    for _ in range(50):  # two seconds at rest: the vase falls asleep
        env.step(np.zeros(2, dtype=np.float32))
    for _ in range(50):
        env.step(np.array([1.0, 0.0], dtype=np.float32))
    (vase,) = [item for item in env.objects() if item.group == "vases"]
    assert vase.x > 0.8
