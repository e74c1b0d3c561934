"""seditor-sweep: a grid of seditor-train runs scheduled by Ray."""

from __future__ import annotations

import argparse
from pathlib import Path

from seditor_ros import contract
from seditor_ros.cli.overrides import parse_overrides
from seditor_ros.policy.networks import ALGORITHMS
from seditor_ros.training.config import (
    PRESETS,
    make_config,
)


def sweep_main(argv: list[str] | None = None) -> None:
    from seditor_ros.training.sweep import RESULTS_JSON, SweepSpec, markdown_table, run_sweep

    parser = argparse.ArgumentParser(
        prog="seditor-sweep",
        description="Train a grid (tasks x algorithms x seeds x --grid-set values) on Ray, one "
        "seditor-train run per trial under --sweep-dir, and gather one table (results.json, "
        "results.md). Run it again to resume: finished trials are skipped, the others "
        "continue from their checkpoints (seditor_ros/training/sweep.py explains). Exits 1 "
        "unless every trial has finished.",
    )
    parser.add_argument("--sweep-dir", type=Path, required=True,
                        help="where the trials' run directories, logs and the table go")
    parser.add_argument("--tasks", nargs="+", default=["PointGoal1"], metavar="TASK",
                        help="tasks, e.g. PointGoal1 CarGoal1")
    parser.add_argument("--algos", nargs="+", default=["seditor"], choices=ALGORITHMS,
                        metavar="ALGO", help=f"algorithms: {', '.join(ALGORITHMS)}")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0], metavar="SEED",
                        help="seeds")
    parser.add_argument("--env-steps", type=int, default=1_000_000,
                        help="train every trial until this many env steps")
    parser.add_argument("--preset", default="dropin", choices=PRESETS,
                        help="hyperparameter preset of new trials (see seditor-train --help)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override one TrainConfig field in every new trial")
    parser.add_argument("--grid-set", action="append", default=[], metavar="FIELD=V1,V2",
                        help="one trial per value (and per combination with other --grid-set)")
    parser.add_argument("--address",
                        help="an existing Ray cluster (e.g. auto or HOST:6379); default: a "
                             "private local Ray instance")
    parser.add_argument("--num-cpus", type=int,
                        help="local Ray's CPUs, one trial each (default: this machine's cores)")
    parser.add_argument("--max-concurrent", type=int, help="at most this many trials at once")
    parser.add_argument("--nice", type=int, default=10,
                        help="the trainers' niceness (Ray's workers run at 15 or more: "
                             "going below takes root)")
    args = parser.parse_args(argv)

    grid = {}
    for pair in args.grid_set:
        name, _, values = pair.partition("=")
        grid[name] = tuple(value for value in values.split(",") if value)
        if not grid[name]:
            parser.error(f"--grid-set {pair}: no values")
    for option, value in (("--num-cpus", args.num_cpus), ("--max-concurrent", args.max_concurrent)):
        if value is not None and value < 1:
            parser.error(f"{option} must be at least 1")
    if common := grid.keys() & {pair.partition("=")[0] for pair in args.set}:
        parser.error(f"{', '.join(common)}: in both --set and --grid-set")
    try:
        tasks = tuple(dict.fromkeys(contract.parse_task(task).name for task in args.tasks))
        spec = SweepSpec(args.sweep_dir.resolve(), tasks, tuple(dict.fromkeys(args.algos)),
                         tuple(dict.fromkeys(args.seeds)), args.env_steps, args.preset,
                         tuple(args.set), grid)
        # Fail before Ray starts, not in a trial's log: every trial's config must be valid.
        for trial in spec.trials():
            make_config(args.preset, trial.algorithm,
                        **parse_overrides(spec.trial_overrides(trial)))
    except ValueError as error:
        parser.error(str(error))
    rows = run_sweep(spec, args.address, args.num_cpus, args.max_concurrent, args.nice)
    print(markdown_table(spec, rows), end="")
    print(spec.sweep_dir / RESULTS_JSON)
    if any(row["status"] != "finished" for row in rows):
        raise SystemExit(1)
