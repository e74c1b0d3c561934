"""Training throughput: env steps/s (including updates) and gradient updates/s.

    .venv/bin/python bench/train_throughput.py [--algos seditor sac-lag] [--seconds 60]
        [--preset cpu] [--set FIELD=VALUE ...]

Runs the real Trainer iteration (32 envs, rollout, λ, one update) on PointGoal1 after the
replay holds the preset's initial random steps, for --seconds per algorithm, and prints
steps/s, updates/s, the share of time spent in updates, and the projected time for 1 M
env steps. Measured, never asserted.
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

from seditor_ros.assessment.results import save_bench_table
from seditor_ros.cli.overrides import parse_overrides
from seditor_ros.training.config import make_config
from seditor_ros.training.trainer import Trainer


def measure(algorithm: str, preset: str, seconds: float, overrides: dict) -> dict[str, float]:
    config = make_config(preset, algorithm, **overrides)
    with tempfile.TemporaryDirectory() as run_dir:
        trainer = Trainer("PointGoal1", algorithm, config, seed=0, run_dir=run_dir)
        pool = trainer.make_pool()
        while trainer.counters.env_steps < trainer.counters.refill_until:
            trainer.iteration(pool)
        steps, updates = trainer.counters.env_steps, trainer.counters.updates
        started = time.perf_counter()
        while time.perf_counter() - started < seconds:
            trainer.iteration(pool)
        elapsed = time.perf_counter() - started
        steps = trainer.counters.env_steps - steps
        updates = trainer.counters.updates - updates
    return {
        "env_steps_per_s": steps / elapsed,
        "updates_per_s": updates / elapsed,
        "minutes_per_million": 1e6 / (steps / elapsed) / 60,
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--algos", nargs="+", default=["seditor", "sac-lag"])
    parser.add_argument("--seconds", type=float, default=60.0)
    parser.add_argument("--preset", default="cpu", choices=("cpu", "paper"))
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE")
    parser.add_argument("--record", type=Path, metavar="TABLE.json",
                        help="also write the figures as a table for seditor-report")
    args = parser.parse_args()
    overrides = parse_overrides(args.set)
    rows = []
    for algorithm in args.algos:
        result = measure(algorithm, args.preset, args.seconds, overrides)
        print(f"{algorithm:16s} preset={args.preset} {overrides or ''}: "
              f"{result['env_steps_per_s']:7.1f} env steps/s, "
              f"{result['updates_per_s']:5.2f} updates/s, "
              f"1 M env steps in {result['minutes_per_million']:.1f} min", flush=True)
        rows.append([algorithm, f"{result['env_steps_per_s']:.0f}",
                     f"{result['updates_per_s']:.2f}", f"{result['minutes_per_million']:.1f} min"])
    if args.record:
        save_bench_table(
            args.record, __file__, sys.argv[1:],
            f"Training on PointGoal1 with the {args.preset} preset, {args.seconds:g} s per "
            "algorithm after the replay buffer's first fill.",
            ["algorithm", "env steps/s", "updates/s", "1 M env steps in"], rows)


if __name__ == "__main__":
    main()
