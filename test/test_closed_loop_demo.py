"""`make demo` end to end, tiny: four configurations through ROS, the table, the GIF; the
planner's episodes over ROS are those of the same planner run in the env."""

from __future__ import annotations

import torch
from PIL import Image
from test_nodes_support import over_ros

from seditor_ros import contract, demo
from seditor_ros.planner import goal_seeking_action
from seditor_ros.seeds import SCREENING_SEED
from sim_bridge.world import SafetyGymEnv

EPISODES, MAX_STEPS = 2, 150
SEED = SCREENING_SEED + 2
"""Layouts where the planner reaches both goals within the cap, violating in the first."""


def planner_in_env(task: str, seed: int) -> list[str]:
    """The demo's per-episode record (S/F then violating steps) of the scripted planner
    alone, run in the env with the demo's step cap."""
    layout = contract.layout_for_task(task)
    env = SafetyGymEnv(task)
    stack = contract.FrameStack()
    observation = stack.reset(env.reset(seed=seed)[0])
    records = []
    for _ in range(EPISODES):
        goals = violations = 0
        for _ in range(MAX_STEPS):
            action = over_ros(goal_seeking_action(layout, observation[None])[0])
            frame, _, terminated, truncated, info = env.step(action)
            goals, violations = goals + bool(info["goal_met"]), violations + (info["cost"] > 0)
            observation = stack.push(frame)
            if terminated or truncated:
                break
        records.append(f"{'S' if goals else 'F'}{violations}")
        observation = stack.reset(env.reset()[0])
    return records


def test_demo_prints_the_side_by_side_table_and_writes_a_gif(tmp_path, capsys) -> None:
    gif = tmp_path / "demo.gif"
    missing = tmp_path / "no_such.safetensors"  # the untrained fallback, with its note
    threads = torch.get_num_threads()
    try:
        code = demo.main([
            "--episodes", str(EPISODES), "--max-steps", str(MAX_STEPS),
            "--seed", str(SEED), "--checkpoint", str(missing), "--gif", str(gif),
        ])
    finally:
        torch.set_num_threads(threads)  # the demo runs with one, as the nodes do
    output = capsys.readouterr().out
    assert code == 0, output
    assert "NO TRAINED CHECKPOINT" in output
    rows = {
        line.split("  ")[0]: line.split()[-4:]
        for line in output.splitlines()
        if line.startswith(("UM ", "planner "))
    }
    assert set(rows) == {"UM + editor", "UM alone", "planner + editor", "planner alone"}
    for episodes, success, violations, length in rows.values():
        assert episodes == str(EPISODES) and 0.0 <= float(success) <= 1.0
        assert float(violations) >= 0.0 and 0 < float(length) <= MAX_STEPS
    # The untrained UM stands still: every one of its episodes runs into the cap.
    assert rows["UM alone"][3] == f"{MAX_STEPS:.1f}"
    # An untrained editor edits nothing: with it and without, the same episodes; and the
    # planner's over ROS are the planner's in the env, episode by episode.
    episodes = {line[2:20].strip(): line[20:].split()  # "  <name:18> S0 F3 ..."
                for line in output.splitlines() if line.startswith(("  UM ", "  planner "))}
    assert rows["UM + editor"] == rows["UM alone"]
    assert rows["planner + editor"] == rows["planner alone"]
    assert episodes["planner + editor"] == episodes["planner alone"]
    assert episodes["planner alone"] == planner_in_env("PointGoal1", SEED) == ["S19", "S0"]
    with Image.open(gif) as image:
        assert image.n_frames > 1
