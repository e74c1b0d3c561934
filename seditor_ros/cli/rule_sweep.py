"""seditor-rule-sweep: the rule shield over its grid beside a learned editor."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from seditor_ros.assessment.actors import (
    PROPOSAL_SOURCES,
)
from seditor_ros.cli.overrides import gate_threshold
from seditor_ros.seeds import SCREENING_SEED


def rule_sweep_main(argv: list[str] | None = None) -> None:
    from seditor_ros.assessment.rule_sweep import RULE_GRID, plot_frontier, sweep_rule_shield

    parser = argparse.ArgumentParser(
        prog="seditor-rule-sweep",
        description="Tune the rule shield fairly: every setting of its grid "
        f"({', '.join(f'{k} {v}' for k, v in RULE_GRID.items())}) behind a proposer, beside "
        "the learned shield and no shield on the same layouts; plot the violations-success "
        "frontier. Sweep on screening seeds; report the best setting on held-out ones.",
    )
    parser.add_argument("checkpoints", nargs="+", type=Path, metavar="CHECKPOINT",
                        help="one learned shield per task")
    parser.add_argument("--proposals", choices=PROPOSAL_SOURCES, default="planner")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per setting")
    parser.add_argument("--seed", type=int, default=SCREENING_SEED)
    parser.add_argument("--json", type=Path, help="write every figure here")
    parser.add_argument("--plot", type=Path, default=Path("docs/shield_frontier.png"))
    parser.add_argument("--gate-thresholds", type=gate_threshold, nargs="+", default=[],
                        help="drop-in editors: also run the learned shield at these gate "
                             "thresholds (P(unsafe)), its own knob")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        sweeps = [sweep_rule_shield(path, args.proposals, args.episodes, args.seed,
                                    args.gate_thresholds)
                  for path in args.checkpoints]
    except ValueError as error:
        parser.error(str(error))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(sweeps, indent=2))
    plot_frontier(sweeps, args.plot)
    for sweep in sweeps:
        print(f"{sweep['task']}, {args.proposals} proposes, {args.episodes} episodes from seed "
              f"{args.seed}: success, violating steps / episode, length x alone, stuck")
        learned = [("learned" if row["gate_threshold"] is None else
                     f"learned, gate threshold {row['gate_threshold']}"
                     + (" (shipped)" if index == 0 else ""), row)
                   for index, row in enumerate([sweep["learned"], *sweep["learned_settings"]])]
        for name, row in [("no shield", sweep["alone"]), *learned]:
            dominance = ""
            if name != "no shield":
                dominance = (" <- dominates every rule setting" if row["dominates_every_rule"]
                             else " (dominates not every rule setting)")
            print(f"  {name:60s} {row['success_rate']:.2f}  {row['violations_per_episode']:.2f}"
                  f"  {row['episode_length'] / sweep['alone']['episode_length']:.2f}"
                  f"  {row['stuck_episodes']}{dominance}")
        for row in sweep["rules"]:
            best = " <- best" if row["grid"] == sweep["best_rule"] else ""
            print(f"  rule {json.dumps(row['grid']):55s} {row['success_rate']:.2f}  "
                  f"{row['violations_per_episode']:.2f}  {row['episode_length_ratio']:.2f}  "
                  f"{row['stuck_episodes']}{best}")
    print(args.plot)
