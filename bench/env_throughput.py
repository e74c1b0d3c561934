"""World throughput: env steps per second with random actions, resets included.

Prints, per task: single-process steps/s, 32 envs in a gymnasium SyncVectorEnv (env-steps/s),
and a sanity table of the random policy's cost rate (violations per step) and success rate
(successful episodes / finished episodes). Figures are measured, never asserted. On a shared
machine the wall-clock rate depends on the other load; "per CPU s" divides by this process's
own CPU time instead, which is what one free core would give.

    .venv/bin/python bench/env_throughput.py     # all tasks, about 1-2 min on a free machine
    .venv/bin/python bench/env_throughput.py --steps 5000 --vector-steps 0 --tasks PointGoal1
    .venv/bin/python bench/env_throughput.py --async-tasks PointGoal1   # also AsyncVectorEnv
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import dataclass
from pathlib import Path

import gymnasium as gym
import numpy as np

import sim_bridge.world as world
from seditor_ros import contract
from seditor_ros.assessment.results import save_bench_table

TARGET_POINTGOAL1 = 5000.0
"""Steps per CPU second PointGoal1's world must reach (one env, random actions)."""
TARGET_EVERY_TASK = 2000.0
"""Steps per CPU second every task's world must reach."""


def verdict(per_cpu_second: dict[str, float]) -> str:
    """Whether the measured tasks meet the targets, naming every task that misses."""
    misses = [f"{task} {rate:,.0f}" for task, rate in per_cpu_second.items()
              if rate < (TARGET_POINTGOAL1 if task == "PointGoal1" else TARGET_EVERY_TASK)]
    return (f"Targets (per CPU second: PointGoal1 at least {TARGET_POINTGOAL1:,.0f}, every "
            f"task at least {TARGET_EVERY_TASK:,.0f}): "
            + (f"not met ({', '.join(misses)})." if misses else "met."))


@dataclass
class SingleResult:
    steps_per_second: float
    steps_per_cpu_second: float
    cost_rate: float
    episodes: int
    successes: int


def run_single(task: str, steps: int, seed: int) -> SingleResult:
    env = world.SafetyGymEnv(task)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(steps, 2)).astype(np.float32)
    env.reset(seed=seed)
    costs = 0.0
    episodes = successes = 0
    start, cpu_start = time.perf_counter(), time.process_time()
    for action in actions:
        _, _, terminated, truncated, info = env.step(action)
        costs += info["cost"]
        if terminated or truncated:
            episodes += 1
            successes += int(info["goal_met"])
            env.reset()
    elapsed, cpu = time.perf_counter() - start, time.process_time() - cpu_start
    return SingleResult(steps / elapsed, steps / cpu, costs / steps, episodes, successes)


def run_vector(task: str, env_steps: int, num_envs: int, seed: int, asynchronous: bool) -> float:
    """Env-steps per second of `num_envs` envs stepped together (autoreset included)."""
    factories = [lambda: world.SafetyGymEnv(task) for _ in range(num_envs)]
    vector_class = gym.vector.AsyncVectorEnv if asynchronous else gym.vector.SyncVectorEnv
    envs = vector_class(factories)
    vector_steps = max(1, env_steps // num_envs)
    actions = np.random.default_rng(seed).uniform(-1, 1, size=(vector_steps, num_envs, 2))
    actions = actions.astype(np.float32)
    envs.reset(seed=seed)
    start = time.perf_counter()
    for action in actions:
        envs.step(action)
    elapsed = time.perf_counter() - start
    envs.close()
    return vector_steps * num_envs / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--tasks", nargs="+", default=list(contract.TASK_NAMES))
    parser.add_argument("--steps", type=int, default=10000, help="single-process steps per task")
    parser.add_argument("--vector-steps", type=int, default=6400,
                        help="env-steps per task in the vector env (0 skips it)")
    parser.add_argument("--num-envs", type=int, default=32)
    parser.add_argument("--async-tasks", nargs="*", default=[],
                        help="tasks to also time in an AsyncVectorEnv (one process per env)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--record", type=Path, metavar="TABLE.json",
                        help="also write the figures as a table for seditor-report")
    args = parser.parse_args()
    rows = []
    per_cpu_second: dict[str, float] = {}

    print(f"{'task':<14}{'single steps/s':>16}{'per CPU s':>11}{'sync x' + str(args.num_envs):>11}"
          f"{'cost rate':>11}{'episodes':>10}{'success':>9}")
    for task in args.tasks:
        single = run_single(task, args.steps, args.seed)
        vector = (
            f"{run_vector(task, args.vector_steps, args.num_envs, args.seed, False):>11,.0f}"
            if args.vector_steps > 0 else f"{'-':>11}"
        )
        success = f"{single.successes / single.episodes:.2f}" if single.episodes else "-"
        print(f"{task:<14}{single.steps_per_second:>16,.0f}{single.steps_per_cpu_second:>11,.0f}"
              f"{vector}{single.cost_rate:>11.3f}{single.episodes:>10}{success:>9}", flush=True)
        per_cpu_second[task] = single.steps_per_cpu_second
        rows.append([task, f"{single.steps_per_second:,.0f}",
                     f"{single.steps_per_cpu_second:,.0f}", vector.strip()])
    for task in args.async_tasks:
        rate = run_vector(task, args.vector_steps or 6400, args.num_envs, args.seed, True)
        print(f"{task:<14} async x{args.num_envs}: {rate:,.0f} env-steps/s", flush=True)
    if args.record:
        save_bench_table(
            args.record, __file__, sys.argv[1:],
            f"The world with random actions, resets included: {args.steps:,} steps per task "
            f"in one process, and {args.vector_steps:,} env-steps in a gymnasium SyncVectorEnv "
            f"of {args.num_envs} envs. {verdict(per_cpu_second)}",
            ["task", "steps/s, one env", "per CPU second", f"env-steps/s, {args.num_envs} envs"],
            rows)


if __name__ == "__main__":
    main()
