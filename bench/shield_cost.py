"""Per-message cost of each shield on the same inputs, in one run (measured, never asserted).

For one task: real observations from a planner-driven episode, the planner's proposals, and
for each shield the time of one edit as a node makes it (one observation, one proposal, one
torch thread): the learned editor (`ShieldPolicy.edit`, its gate included), the rule
shield (`rule_shield.shield_actions` on a batch of one) and the escape-aware backstop alone
on the editor's commands (`rule_shield.backstop.Backstop`, what the hybrid adds to the
editor). Nav2's
collision_monitor README quotes about 4.5 ms per 360-point scan on its hardware, for scale.

    .venv/bin/python bench/shield_cost.py --task PointGoal1 --iterations 5000
    .venv/bin/python bench/shield_cost.py --record results/bench/shield_cost-PointGoal1.json
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import torch

from seditor_ros import contract
from seditor_ros.assessment.results import save_bench_table
from seditor_ros.nodes.common import checkpoint_path
from seditor_ros.planner import goal_seeking_action
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.rule_shield import load_parameters, shield_actions
from seditor_ros.rule_shield.backstop import Backstop
from sim_bridge.world import SafetyGymEnv


def planner_episode(task: str, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Stacked observations and the planner's proposals along one planner-driven episode."""
    layout = contract.layout_for_task(task)
    env = SafetyGymEnv(task)
    stack = contract.FrameStack()
    observation = stack.reset(env.reset(seed=20_000)[0])
    observations, proposals = [], []
    for _ in range(steps):
        proposal = goal_seeking_action(layout, observation)
        observations.append(observation)
        proposals.append(proposal)
        frame, _, terminated, truncated, _ = env.step(proposal)
        done = terminated or truncated
        observation = stack.reset(env.reset()[0]) if done else stack.push(frame)
    return np.array(observations), np.array(proposals)


def percentiles_ms(seconds: list[float]) -> str:
    p50, p99, worst = np.percentile(np.asarray(seconds) * 1e3, [50, 99, 100])
    return f"p50 {p50:.3f} ms  p99 {p99:.3f} ms  max {worst:.3f} ms"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="PointGoal1")
    parser.add_argument("--checkpoint", default="", help="default: models/<task>.safetensors")
    parser.add_argument("--iterations", type=int, default=5000)
    parser.add_argument("--record", type=Path, metavar="TABLE.json",
                        help="also write the figures as a table for seditor-report")
    args = parser.parse_args()
    torch.set_num_threads(1)
    policy = ShieldPolicy.load(checkpoint_path(args.checkpoint, args.task))
    rule = load_parameters(policy.layout.robot)
    editor_layout = policy.editor_layout
    observations, proposals = planner_episode(args.task, 500)
    editor_observations = policy.editor_observation(observations)
    edited = np.stack([policy.edit(observation, proposal)[0]
                       for observation, proposal in zip(editor_observations, proposals,
                                                        strict=True)])
    backstop = Backstop.for_task(args.task, editor_layout)
    shields = {
        "learned editor (ShieldPolicy.edit)":
            lambda i: policy.edit(editor_observations[i], proposals[i]),
        "rule shield (shield_actions, batch of 1)":
            lambda i: shield_actions(editor_layout, editor_observations[i : i + 1],
                                     proposals[i : i + 1], rule),
        "backstop alone (Backstop, batch of 1)":
            lambda i: backstop(editor_observations[i : i + 1], edited[i : i + 1]),
    }
    print(f"{args.task}, {args.iterations} edits each, the same {len(proposals)} planner "
          f"inputs in turn, one thread:")
    rows = []
    for name, edit in shields.items():
        for index in range(200):  # warm-up
            edit(index % len(proposals))
        durations = []
        for index in range(args.iterations):
            start = time.perf_counter()
            edit(index % len(proposals))
            durations.append(time.perf_counter() - start)
        print(f"  {name:42s} {percentiles_ms(durations)}")
        rows.append([name, *(f"{value:.3f} ms" for value in np.percentile(
            np.asarray(durations) * 1e3, [50, 99, 100]))])
    if args.record:
        save_bench_table(
            args.record, __file__, sys.argv[1:],
            f"{args.task}: each shield's cost per edit on the same {len(proposals)} planner "
            f"inputs in turn, {args.iterations} edits, one thread.",
            ["shield", "p50", "p99", "max"], rows)


if __name__ == "__main__":
    main()
