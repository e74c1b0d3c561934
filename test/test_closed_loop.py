"""End to end over real DDS in lockstep: the observation the safety editor assembles from
the bridge's messages is the env's stacked observation, and sim_bridge -> utility_maker ->
safety_editor gives the same actions and costs as the same checkpoint run in the env, behind
the UM and behind the scripted planner."""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np
import pytest
from geometry_msgs.msg import Twist
from test_nodes_support import (
    over_ros,
    random_checkpoint,
    record_lockstep_loop,
    run_shield_in_env,
)

from seditor_ros import contract
from seditor_ros.nodes import conversions
from seditor_ros.nodes.goal_planner import GoalPlanner
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.nodes.utility_maker import UtilityMaker
from seditor_ros.planner import goal_seeking_action
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.rule_shield.backstop import Backstop
from sim_bridge.bridge_node import SimBridge
from sim_bridge.world import EPISODE_STEPS, SafetyGymEnv

TASK = "PointGoal1"
LAYOUT = contract.layout_for_task(TASK)
SEED = 3


def test_editor_observation_equals_the_env_stack_over_200_steps(ros, tmp_path) -> None:
    checkpoint = random_checkpoint(tmp_path)
    bridge = ros.add(SimBridge(**ros.kwargs(task=TASK, seed=SEED)))
    # The editor only observes here: its (fail-safe) output must not step the bridge.
    editor = ros.add(SafetyEditor(
        **ros.kwargs(checkpoint=str(checkpoint), sensor_sync="stamp"),
        cli_args=["--ros-args", "-r", "cmd_vel:=unused"],
    ))
    command = ros.helper_node().create_publisher(Twist, "cmd_vel", 10)
    # A drop-in editor assembles only what it sees (no goal lidar): those columns of the env's.
    layout = contract.layout_for_task(TASK)
    columns = contract.stacked_columns(layout, contract.editor_layout(layout, "cost_groups"))
    env = SafetyGymEnv(TASK)
    stack = contract.FrameStack()
    expected = stack.reset(env.reset(seed=SEED)[0])
    rng = np.random.default_rng(SEED)
    worst, restarts = 0.0, 0
    for step in range(200):
        stamp_ns = env.step_count * 20_000_000  # sim time since the episode's reset
        assert ros.spin_until(
            lambda s=stamp_ns: editor.latest_set is not None and editor.latest_set.stamp_ns == s,
            10.0,
        ), f"editor never assembled the set of step {step}"
        seen = editor.latest_set.observation
        worst = max(worst, float(np.abs(seen - expected[columns]).max()))
        restarts += editor.latest_set.new_episode
        if step == 120:  # end an episode early in both worlds: the stack must restart
            for world in (bridge.env, env):
                goal = next(obj for obj in world.objects() if obj.is_goal)
                world.place_robot(goal.x, goal.y, 0.0)
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        command.publish(conversions.twist_from_action("point", action))
        frame, _, terminated, truncated, _ = env.step(over_ros(action))
        expected = stack.reset(env.reset()[0]) if terminated or truncated else stack.push(frame)
    assert worst <= 1e-6
    assert worst == 0.0  # bit for bit: the same contract code on the same float32/float64s
    assert restarts == 2  # the first set and the one after the goal


SHIPPED_GATED = Path(__file__).resolve().parents[1] / "models" / "PointGoal1.safetensors"
"""A real gated drop-in editor (every shipped editor is gated)."""


@pytest.mark.parametrize("proposer", ["utility_maker", "goal_planner", "goal_planner, gated",
                                      "goal_planner, hybrid"])
def test_lockstep_loop_over_dds_equals_the_same_loop_in_the_env(ros, tmp_path, proposer) -> None:
    """sim_bridge -> proposer -> safety_editor over DDS gives the actions and costs of the
    same proposer and editor run in the env: the UM over an episode restart, the scripted
    planner (the drop-in for utility_maker) whose proposals the editor changes, the
    planner behind the shipped gated editor (its backstop off: the learned edit alone),
    which passes a proposal bit for bit where its gate stays shut and edits it as
    ShieldPolicy does where the gate opens, and behind the same editor with `backstop:
    true`, whose commands are the backstop's on the editor's, in the same callback."""
    gated = proposer.endswith(("gated", "hybrid"))
    hybrid = proposer.endswith("hybrid")
    checkpoint = SHIPPED_GATED if gated else random_checkpoint(tmp_path, TASK, seed=1)
    policy = ShieldPolicy.load(checkpoint)
    backstop = Backstop.for_task(TASK, policy.editor_layout)
    lockstep = {"task": TASK, "sensor_sync": "stamp", "stamped": True}
    if proposer == "utility_maker":
        ros.add(UtilityMaker(**ros.kwargs(**lockstep, checkpoint=str(checkpoint))))
        propose, seed, total = policy.propose, SEED, EPISODE_STEPS + 30
    else:
        ros.add(GoalPlanner(**ros.kwargs(**lockstep)))
        # Seed 2: the backstop acts at most of the 150 steps (a hazard ahead from the start).
        propose, seed, total = functools.partial(goal_seeking_action, LAYOUT), (
            2 if hybrid else 5), 150
    editor = ros.add(SafetyEditor(**ros.kwargs(
        **lockstep, checkpoint=str(checkpoint), proposal_stamped=True, sync_proposals=True,
        backstop=hybrid,
    )))
    # The bridge last, so it starts once proposer and editor listen.
    ros.add(SimBridge(**ros.kwargs(task=TASK, seed=seed, stamped=True, max_episodes=2)))
    commands, costs = record_lockstep_loop(ros)
    assert ros.spin_until(lambda: len(costs) >= total, 240.0), f"only {len(costs)} steps"

    def edit(observation: np.ndarray, proposal: np.ndarray) -> np.ndarray:
        seen = policy.editor_observation(observation)
        edited = policy.edit(seen, proposal)[0]
        return backstop(seen[None], edited[None])[0] if hybrid else edited

    proposals, expected_actions, expected_costs = run_shield_in_env(
        TASK, seed, total, propose, edit)
    actions = np.array([action for _, action in commands[:total]])
    np.testing.assert_array_equal(actions, np.array(expected_actions))
    assert costs[:total] == expected_costs
    assert np.abs(actions - np.array(proposals)).max() > 0.1  # the editor did edit
    if hybrid:
        assert editor.acted["backstop"] > 0, editor.acted  # the backstop did act
    elif gated:  # seed 5: the gate opens at 6 of the 150 steps
        passed = [np.array_equal(action, proposal) for action, proposal in zip(
            actions, proposals, strict=True)]
        assert 0 < passed.count(False) < 0.2 * total, passed.count(False)
    if total > EPISODE_STEPS:
        stamps = [stamp for stamp, _ in commands[:total]]
        assert stamps[EPISODE_STEPS] == 0  # episode 2 restarted its stamps and frame stack
