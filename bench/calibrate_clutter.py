"""Calibrate the robot-profile worlds before anything trains on them (issue 31): the naive
follower and the Nav2-like planner alone, no shield, on screening layouts, per profile and
clutter level. Writes results/calibration/clutter-<profile>.json (the world's version with
every episode) and prints the table; the targets are the issue's, reported, never asserted.

    .venv/bin/python bench/calibrate_clutter.py                 # 200 episodes per row
    .venv/bin/python bench/calibrate_clutter.py --profiles jackal   # one profile's file
    .venv/bin/python bench/calibrate_clutter.py --episodes 20   # a quick look (not written)

Targets on the sparse world (Clutter1): the planner succeeds in 0.80-0.95 of the episodes
with collision episodes 3-15 %, the follower collides in at least 30 %; Clutter2 is harder
for both.
"""

from __future__ import annotations

import argparse
import time

from seditor_ros import contract
from seditor_ros.assessment.clutter_episodes import (
    Calibration,
    calibration_row,
    run_clutter_episodes,
    save_calibration,
)
from seditor_ros.assessment.results import REPOSITORY
from seditor_ros.profiles import shipped_profiles
from seditor_ros.seeds import SCREENING_SEED

OUTPUT_DIR = REPOSITORY / "results" / "calibration"
PROPOSERS = ("follower", "planner")
REPORTED_EPISODES = 200


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--episodes", type=int, default=REPORTED_EPISODES)
    parser.add_argument("--profiles", nargs="+", default=shipped_profiles())
    args = parser.parse_args()
    for profile in args.profiles:
        rows = []
        for level in contract.CLUTTER_LEVELS:
            task = contract.ClutterTaskId(level, profile).name
            for proposer in PROPOSERS:
                started = time.perf_counter()
                row = calibration_row(task, proposer, run_clutter_episodes(
                    task, proposer, args.episodes, SCREENING_SEED))
                rows.append(row)
                print(f"{task:28s} {proposer:9s} success {row.successes / row.episodes:.2f} "
                      f"collision episodes {row.collision_episodes / row.episodes:.2f} "
                      f"({time.perf_counter() - started:.0f} s)", flush=True)
        if args.episodes == REPORTED_EPISODES:
            output = OUTPUT_DIR / f"clutter-{profile}.json"
            output.parent.mkdir(parents=True, exist_ok=True)
            calibration = Calibration(contract.PROFILE_LAYOUT_VERSION, SCREENING_SEED, rows)
            save_calibration(output, calibration)
            print(f"wrote {output.relative_to(REPOSITORY)}")

if __name__ == "__main__":
    main()
