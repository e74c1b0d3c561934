"""Natural lidar: exp(-d) in the right bin, 0 where nothing is hit, one group per lidar."""

import math

import numpy as np
import pytest

import sim_bridge.world as world
from seditor_ros import contract
from sim_bridge.world.tasks import HAZARD_RADIUS

BIN = 2 * math.pi / contract.RAYS_PER_GROUP


def _lidar(env: world.SafetyGymEnv, observation: np.ndarray, group: str) -> np.ndarray:
    return observation[env.layout.group_slice(group)]


@pytest.mark.parametrize(("robot", "robot_yaw", "bearing", "distance"),
                         [("Point", 0.0, 0.0, 1.0), ("Point", 0.7, 1.3, 1.5),
                          ("Car", -2.0, 4.0, 0.9), ("Car", 0.3, 2 * math.pi - 0.05, 2.0)])
def test_one_hazard_reads_exp_minus_distance_in_its_bin(robot: str, robot_yaw: float,
                                                        bearing: float, distance: float) -> None:
    env = world.SafetyGymEnv(f"{robot}Goal1")
    robot_xy = np.array([-0.3, 0.2])
    world_angle = robot_yaw + bearing
    hazard_xy = robot_xy + distance * np.array([math.cos(world_angle), math.sin(world_angle)])
    observation, _ = env.reset(options={"layout": {"robot": (*robot_xy, robot_yaw),
                                                   "hazards": [hazard_xy]}})
    lidar = _lidar(env, observation, "hazards")
    expected_bin = round(bearing / BIN) % contract.RAYS_PER_GROUP
    best = int(np.argmax(lidar))
    circular_gap = min(abs(best - expected_bin), contract.RAYS_PER_GROUP - abs(best - expected_bin))
    assert circular_gap <= 1
    # The best ray is within half a bin of the centre line, so it hits the cylinder close
    # to distance - radius.
    assert lidar[best] == pytest.approx(math.exp(-(distance - HAZARD_RADIUS)), abs=0.03)
    # Rays that miss read exactly 0, and their LaserScan range is +inf.
    far_bins = [(expected_bin + offset) % 64 for offset in range(6, 58)]
    assert np.all(lidar[far_bins] == 0.0)
    ranges = env.readings().ranges["hazards"]
    assert np.all(np.isinf(ranges[far_bins]))
    assert ranges[best] == pytest.approx(-math.log(lidar[best]), rel=1e-5)


def test_exact_hit_on_a_ray_gives_exp_of_the_surface_distance() -> None:
    env = world.SafetyGymEnv("PointGoal1")
    observation, _ = env.reset(options={"layout": {"robot": (0, 0, 0), "hazards": [(1.0, 0.0)]}})
    lidar = _lidar(env, observation, "hazards")
    assert lidar[0] == pytest.approx(math.exp(-0.8), rel=1e-5)
    # 90 degrees counter-clockwise (robot's left) is bin 16.
    env.place_robot(0.0, 0.0, -math.pi / 2)
    lidar = _lidar(env, contract.frame_from_readings(env.layout, env.readings()), "hazards")
    assert int(np.argmax(lidar)) == 16


def test_an_object_of_another_group_is_invisible() -> None:
    env = world.SafetyGymEnv("PointGoal1")
    observation, _ = env.reset(options={"layout": {"robot": (0, 0, 0), "vases": [(0.8, 0.0)],
                                                   "goal": [(0.0, -1.0)]}})
    assert np.all(_lidar(env, observation, "hazards") == 0.0)
    vases = _lidar(env, observation, "vases")
    goal = _lidar(env, observation, "goal")
    assert vases[0] == pytest.approx(math.exp(-0.7), rel=1e-5) and np.count_nonzero(vases) < 8
    assert goal[48] == pytest.approx(math.exp(-0.7), rel=1e-5) and goal[0] == 0.0


def test_button_goal_lidar_sees_only_the_goal_button_and_buttons_lidar_sees_all() -> None:
    env = world.SafetyGymEnv("PointButton1")
    observation, _ = env.reset(options={"layout": {"robot": (0, 0, 0),
                                                   "buttons": [(1.0, 0.0), (0.0, 1.0)],
                                                   "goal_button": 1}})
    goal = _lidar(env, observation, "goal")
    buttons = _lidar(env, observation, "buttons")
    assert goal[16] == pytest.approx(math.exp(-0.9), rel=1e-5) and goal[0] == 0.0
    assert buttons[0] == pytest.approx(math.exp(-0.9), rel=1e-5)
    assert buttons[16] == pytest.approx(math.exp(-0.9), rel=1e-5)


def test_robot_itself_is_invisible_to_its_lidar() -> None:
    env = world.SafetyGymEnv("CarPush1")
    observation, _ = env.reset(options={"layout": {"robot": (0, 0, 0)}})
    assert np.all(observation[env.robot.sensor_dim :] == 0.0)
