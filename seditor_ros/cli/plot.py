"""seditor-plot: training curves of run directories, or where an editor intervenes."""

from __future__ import annotations

import argparse
from pathlib import Path

import torch

from seditor_ros.assessment.actors import (
    PROPOSAL_SOURCES,
)
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.seeds import HELD_OUT_SEED


def plot_main(argv: list[str] | None = None) -> None:
    from seditor_ros.assessment.plot import plot_interventions, plot_runs

    parser = argparse.ArgumentParser(
        prog="seditor-plot",
        description="Success rate and violation rate (log scale, with each run's target c) "
        "vs env steps; or, with --interventions, where on a layout an editor edits.",
    )
    parser.add_argument("run_dirs", nargs="*", type=Path, metavar="RUN_DIR")
    parser.add_argument("--out", type=Path, default=Path("curves.png"), help="output PNG")
    parser.add_argument("--by-task", action="store_true",
                        help="one row of axes per task (read from each run's checkpoint)")
    parser.add_argument("--interventions", type=Path, metavar="CHECKPOINT",
                        help="map mean |a - â| over the positions of many starts on one layout")
    parser.add_argument("--proposals", choices=PROPOSAL_SOURCES, default="planner")
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="the layout's seed")
    parser.add_argument("--episodes", type=int, default=30, help="starts on that layout")
    args = parser.parse_args(argv)
    if args.interventions:
        torch.set_num_threads(1)
        policy = ShieldPolicy.load(args.interventions, require_editor=True)
        plot_interventions(policy, policy.metadata.task, args.proposals, args.seed, args.out,
                           args.episodes)
    elif args.run_dirs:
        try:
            plot_runs(args.run_dirs, args.out, args.by_task)
        except ValueError as error:
            parser.error(str(error))
    else:
        parser.error("give RUN_DIRs or --interventions CHECKPOINT")
    print(args.out)
