"""seditor-backstop-sweep: tune the hybrid shield's backstop on screening layouts."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from seditor_ros.assessment.actors import PROPOSAL_SOURCES
from seditor_ros.seeds import SCREENING_SEED, held_out_block


def backstop_sweep_main(argv: list[str] | None = None) -> None:
    from seditor_ros.assessment.backstop_sweep import (
        BACKSTOP_GRID,
        CHOICE_RULE,
        PROFILE_GRID,
        sweep_backstop,
    )

    parser = argparse.ArgumentParser(
        prog="seditor-backstop-sweep",
        description="Tune the backstop: the hybrid (a checkpoint's editor, then the backstop) "
        f"at every setting of its grid (Safety Gym: {BACKSTOP_GRID}; robot profiles: "
        f"{PROFILE_GRID}) behind a proposer on screening layouts; the chosen setting: "
        f"{CHOICE_RULE}.",
    )
    parser.add_argument("checkpoint", type=Path, help="the learned editor the backstop follows")
    parser.add_argument("--proposals", choices=PROPOSAL_SOURCES, default="planner")
    parser.add_argument("--episodes", type=int, default=1000, help="episodes per setting")
    parser.add_argument("--seed", type=int, default=SCREENING_SEED)
    parser.add_argument("--json", type=Path, help="write every figure here, e.g. "
                        "results/backstop_sweep/PointGoal1-planner.json")
    args = parser.parse_args(argv)
    if held_out_block(args.seed) is not None:
        parser.error(f"seed {args.seed} is held out: tune on screening seeds only")
    torch.set_num_threads(1)
    sweep = sweep_backstop(args.checkpoint, args.proposals, args.episodes, args.seed)
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(sweep, indent=2))
    print(f"{sweep['task']}, the hybrid behind {args.proposals}, {args.episodes} episodes from "
          f"seed {args.seed}: success, violating episodes (steps), stuck, length")
    for row in sweep["rows"]:
        chosen = " <- chosen" if row["grid"] == sweep["chosen"] else ""
        print(f"  {json.dumps(row['grid']):55s} {row['success_rate']:.3f}  "
              f"{row['violating_episodes']} ({row['violations']})  {row['stuck_episodes']}  "
              f"{row['episode_length']:.1f}{chosen}")
