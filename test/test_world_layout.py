"""Layouts and determinism: seeds reproduce whole episodes, keep-outs always hold."""

import numpy as np
import pytest

import sim_bridge.world as world
from sim_bridge.world.layout import keepout_violations
from sim_bridge.world.tasks import LAYOUT_MARGIN


def _rollout(task: str, seed: int, steps: int = 300) -> tuple[np.ndarray, np.ndarray]:
    env = world.SafetyGymEnv(task)
    observation, _ = env.reset(seed=seed)
    actions = np.random.default_rng(1234).uniform(-1, 1, size=(steps, 2)).astype(np.float32)
    observations, costs = [observation], []
    for action in actions:
        observation, _, terminated, truncated, info = env.step(action)
        observations.append(observation)
        costs.append(info["cost"])
        if terminated or truncated:
            observation, _ = env.reset()
            observations.append(observation)
    return np.array(observations), np.array(costs)


@pytest.mark.parametrize("task", ["PointGoal2", "CarButton1", "PointPush1"])
def test_same_seed_gives_an_identical_300_step_rollout(task: str) -> None:
    first_observations, first_costs = _rollout(task, seed=7)
    second_observations, second_costs = _rollout(task, seed=7)
    np.testing.assert_array_equal(first_observations, second_observations)
    np.testing.assert_array_equal(first_costs, second_costs)


def test_different_seeds_give_different_layouts() -> None:
    env = world.SafetyGymEnv("PointGoal1")
    starts = []
    for seed in range(5):
        env.reset(seed=seed)
        starts.append((env.robot_pose(), [(item.x, item.y) for item in env.objects()]))
    for i in range(len(starts)):
        for j in range(i):
            assert starts[i] != starts[j]
    other_observation, _ = world.SafetyGymEnv("PointGoal1").reset(seed=1)
    observation, _ = env.reset(seed=0)
    assert not np.array_equal(observation, other_observation)


@pytest.mark.parametrize("task", ["PointGoal1", "PointGoal2", "CarButton1", "CarButton2",
                                  "PointPush1", "CarPush2"])
def test_500_resets_never_violate_keepouts(task: str) -> None:
    env = world.SafetyGymEnv(task)
    env.reset(seed=11)
    half = env.task_spec.extent - LAYOUT_MARGIN
    yaws = []
    for _ in range(500):
        env.reset()
        layout = env.start_layout
        assert keepout_violations(env.task_spec, layout) == []
        for array in layout.positions.values():
            assert np.all(np.abs(array) <= half)
        x, y, yaw = env.robot_pose()
        assert (x, y) == pytest.approx(layout.robot[:2])
        yaws.append(yaw)
    # The robot's heading is random too.
    assert np.ptp(yaws) > 5.0


def test_a_crowded_layout_fails_with_a_clear_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import sim_bridge.world.layout as layout_module

    monkeypatch.setattr(layout_module, "DRAWS_PER_OBJECT", 1)
    monkeypatch.setattr(layout_module, "LAYOUT_ATTEMPTS", 1)
    spec = world.task_spec("PointGoal2")
    with pytest.raises(world.LayoutError, match="too crowded"):
        for seed in range(50):
            world.sample_layout(spec, np.random.default_rng(seed))


def test_explicit_layouts_reject_unknown_or_too_many_objects() -> None:
    env = world.SafetyGymEnv("PointGoal1")
    with pytest.raises(ValueError, match="has no"):
        env.reset(options={"layout": {"robot": (0, 0, 0), "pillars": [(1, 1)]}})
    with pytest.raises(ValueError, match="has 1 vases"):
        env.reset(options={"layout": {"vases": [(1, 1), (1, -1)]}})
