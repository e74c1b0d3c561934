"""seditor-screen: pick a snapshot and gate threshold on the screening seeds."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import torch

from seditor_ros.cli.overrides import gate_threshold
from seditor_ros.seeds import SCREENING_SEED


def screen_main(argv: list[str] | None = None) -> None:
    from seditor_ros.assessment.screening import (
        FINALIST_SOURCES,
        markdown_table,
        screen,
        screen_finalists,
    )

    parser = argparse.ArgumentParser(
        prog="seditor-screen",
        description="Measure the drop-in targets for checkpoints (e.g. a run's snapshots) "
        "behind every proposal source on the same layouts, and pick one: the most targets "
        "met, ties by the rule printed with the choice; with --finalist-episodes, among the "
        "best of stage 1 measured again on more episodes. Decide on screening seeds, then "
        "report the chosen one with seditor-eval on the held-out seeds.",
    )
    parser.add_argument("checkpoints", nargs="+", type=Path, metavar="CHECKPOINT")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per source")
    parser.add_argument("--seed", type=int, default=SCREENING_SEED,
                        help="first layout seed (default: the screening ones)")
    parser.add_argument("--gate-thresholds", type=gate_threshold, nargs="+",
                        help="drop-in editors: also try these gate thresholds (P(unsafe)); "
                             "each checkpoint x threshold is one candidate")
    parser.add_argument("--finalist-episodes", type=int, metavar="N",
                        help=f"stage 2: the candidates that meet the most targets, again "
                             f"behind {' and '.join(FINALIST_SOURCES)} on N episodes (the "
                             f"layouts of seditor-eval --seed SEED --episodes N), chosen by "
                             f"the same rule; e.g. 2000")
    parser.add_argument("--json", type=Path, help="also write every figure here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    screened = screen(args.checkpoints, args.episodes, args.seed, args.gate_thresholds)
    print(f"{screened['task']}, {args.episodes} episodes per source from seed {args.seed}:\n")
    print(markdown_table(screened))
    deciding = screened
    if args.finalist_episodes:
        deciding = screened["finalists"] = screen_finalists(
            screened, args.finalist_episodes, args.seed)
        print(f"\nstage 2: the {len(deciding['results'])} candidates that meet the most "
              f"targets, {args.finalist_episodes} episodes behind "
              f"{' and '.join(FINALIST_SOURCES)} from seed {args.seed} (teleop and arc rows "
              f"from stage 1):\n")
        print(markdown_table(deciding))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(screened, indent=2))
    chosen = deciding["results"][deciding["chosen"]]
    print(f"\nchosen ({screened['rule']}): {chosen['checkpoint']}, gate threshold "
          f"{chosen['gate_threshold']}")
    for target, met in chosen["targets"].items():
        print(f"  {'met' if met else 'MISSED':6s} {target}")
