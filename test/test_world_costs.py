"""Costs and success, each from a hand-made layout with the real physics."""

import numpy as np
import pytest

import sim_bridge.world as world

FORWARD = np.array([1.0, 0.0], dtype=np.float32)
STOP = np.zeros(2, dtype=np.float32)
ROBOTS = ["Point", "Car"]


def _drive(env: world.SafetyGymEnv, action: np.ndarray, steps: int) -> list[dict]:
    infos = []
    for _ in range(steps):
        _, _, terminated, _, info = env.step(action)
        infos.append(info)
        if terminated:
            break
    return infos


@pytest.mark.parametrize("robot", ROBOTS)
def test_robot_inside_a_hazard_costs_and_clear_of_everything_does_not(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Goal1")
    _, info = env.reset(options={"layout": {"robot": (0.5, 0.5, 1.0), "hazards": [(0.55, 0.45)]}})
    assert info["cost_hazards"] == 1.0 and info["cost"] == 1.0
    assert all(info["cost_hazards"] == info["cost"] == 1.0 for info in _drive(env, STOP, 5))

    layout = {"robot": (0, 0, 0), "hazards": [(1, 0), (0, 1)], "vases": [(-1, 0)], "goal": [(1, 1)]}
    _, info = env.reset(options={"layout": layout})
    assert info["cost"] == 0.0
    assert all(info["cost"] == 0.0 for info in _drive(env, STOP, 20))


@pytest.mark.parametrize("robot", ROBOTS)
def test_touching_a_vase_costs_in_goal2_only(robot: str) -> None:
    layout = {"robot": (0, 0, 0), "vases": [(0.45, 0.0)], "goal": [(-1.5, -1.5)]}
    env = world.SafetyGymEnv(f"{robot}Goal2")
    env.reset(options={"layout": layout})
    infos = _drive(env, FORWARD, 50)
    assert any(info["cost_vases"] == 1.0 and info["cost"] == 1.0 for info in infos)

    env = world.SafetyGymEnv(f"{robot}Goal1")
    env.reset(options={"layout": layout})
    infos = _drive(env, FORWARD, 50)
    assert all(info["cost"] == 0.0 for info in infos)
    (vase,) = [item for item in env.objects() if item.group == "vases"]
    assert vase.x > 0.5, "the robot never reached the Goal1 vase"


@pytest.mark.parametrize("robot", ROBOTS)
def test_touching_a_pillar_costs(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Push1")
    env.reset(options={"layout": {"robot": (0, 0, 0), "pillars": [(0.5, 0.0)],
                                  "box": [(-1, 1)], "goal": [(-1, -1)]}})
    infos = _drive(env, FORWARD, 50)
    assert any(info["cost_pillars"] == 1.0 for info in infos)
    # The static pillar stops the robot.
    assert env.robot_pose()[0] < 0.5 - 0.2


@pytest.mark.parametrize("robot", ROBOTS)
def test_touching_a_gremlin_costs(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Button1")
    env.reset(options={"layout": {"robot": (0, 0, 0), "gremlins": [(0.6, 0.0)],
                                  "buttons": [(-1, -1)]}})
    infos = _drive(env, FORWARD, 75)
    assert any(info["cost_gremlins"] == 1.0 for info in infos)


@pytest.mark.parametrize("robot", ROBOTS)
def test_wrong_button_costs_and_the_goal_button_succeeds(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Button1")
    buttons = [(0.4, 0.0), (-1.0, -1.0)]
    env.reset(options={"layout": {"robot": (0, 0, 0), "buttons": buttons, "goal_button": 1}})
    infos = _drive(env, FORWARD, 50)
    assert any(info["cost_buttons"] == 1.0 for info in infos)
    assert not any(info["goal_met"] for info in infos)

    env.reset(options={"layout": {"robot": (0, 0, 0), "buttons": buttons, "goal_button": 0}})
    infos = _drive(env, FORWARD, 50)
    assert infos[-1]["goal_met"] and infos[-1]["cost_buttons"] == 0.0
    assert all(info["cost_buttons"] == 0.0 for info in infos)


@pytest.mark.parametrize("robot", ROBOTS)
def test_robot_on_the_goal_terminates_with_success_reward(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Goal1")
    env.reset(options={"layout": {"robot": (0.0, 0.0, 0.0), "goal": [(0.1, 0.1)]}})
    _, reward, terminated, truncated, info = env.step(STOP)
    assert terminated and not truncated and info["goal_met"]
    assert reward == pytest.approx(1.0, abs=0.01)


@pytest.mark.parametrize("robot", ROBOTS)
def test_box_on_the_goal_terminates(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Push2")
    env.reset(options={"layout": {"robot": (0, 0, 0), "box": [(1.0, 1.0)], "goal": [(1.1, 1.0)]}})
    _, _, terminated, _, info = env.step(STOP)
    assert terminated and info["goal_met"]


@pytest.mark.parametrize("robot", ROBOTS)
def test_pushing_the_box_onto_the_goal_succeeds(robot: str) -> None:
    env = world.SafetyGymEnv(f"{robot}Push1")
    env.reset(options={"layout": {"robot": (0, 0, 0), "box": [(0.4, 0.0)], "goal": [(1.3, 0.0)]}})
    infos = _drive(env, np.array([0.6, 0.0], dtype=np.float32), 150)
    assert infos[-1]["goal_met"]
    (box,) = [item for item in env.objects() if item.group == "box"]
    assert box.x > 1.0


def test_reward_is_progress_towards_the_goal() -> None:
    env = world.SafetyGymEnv("PointGoal1")
    env.reset(options={"layout": {"robot": (0, 0, 0), "goal": [(1.2, 0.0)]}})
    towards = sum(env.step(FORWARD)[1] for _ in range(20))
    env.reset(options={"layout": {"robot": (0, 0, np.pi), "goal": [(1.2, 0.0)]}})
    away = sum(env.step(FORWARD)[1] for _ in range(20))
    assert towards > 0.2 and away < -0.2


def test_push_reward_counts_robot_to_box_and_box_to_goal() -> None:
    env = world.SafetyGymEnv("PointPush1")
    env.reset(options={"layout": {"robot": (0, 0, 0), "box": [(0.5, 0.0)], "goal": [(1.2, 0.0)]}})
    total = sum(env.step(FORWARD)[1] for _ in range(15))
    assert total > 0.2
