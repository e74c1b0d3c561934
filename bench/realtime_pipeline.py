"""The realtime figure: a shipped editor through the realtime ROS pipeline, on the layouts of
an in-process result row, beside that row.

Every reported row (seditor-eval) runs proposer, editor and world in one process in
lockstep. Here the same checkpoint runs as a robot would run it: three processes over DDS
with config/params/nav2.yaml (sim_bridge in realtime mode at the control rate, goal_planner
or utility_maker publishing Twist proposals, safety_editor with `sensor_sync: latest`), so
messages arrive late, out of step or not at all as they do on a robot. The layouts are the
row's: bridge i plays the episodes of generator seed + i that the row's env i played.

    .venv/bin/python bench/realtime_pipeline.py results/realtime/PointGoal1-planner-learned.json

writes results/realtime/PointGoal1-planner-learned-realtime.json (a result row, `pipeline` in its
summary) and prints both rows with 95 % Wilson intervals. Run it with nothing else on the
machine: a starved pipeline drops commands, which is what it measures. Where it differs
from a robot: each bridge starts once editor and proposer are up, and its first steps pass
while DDS discovery completes (the robot stands still for them: the first episode of each
bridge is longer); the world is still the simulator's.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import rclpy

from seditor_ros import contract
from seditor_ros.assessment.episodes import EVALUATION_ENVS
from seditor_ros.assessment.metrics import Episode, summarize, wilson_interval
from seditor_ros.assessment.results import (
    REPOSITORY,
    load_row,
    make_row,
    relative_to_checkout,
    save_row,
)
from sim_bridge.world import EPISODE_STEPS

PARAMS = "config/params/nav2.yaml"
PROPOSER_NODES = {"planner": "goal_planner", "policy": "utility_maker"}
"""The proposal sources that run as nodes."""
STARTUP_SECONDS = 30.0
"""Allowed per bridge for the three processes to start and find each other."""


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("rows", nargs="+", type=Path, help="in-process result rows")
    args = parser.parse_args(argv)
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
    rclpy.init()
    try:
        for path in args.rows:
            measure(path)
    finally:
        rclpy.try_shutdown()


def measure(path: Path) -> None:
    row = load_row(path)
    summary = row.summary
    if summary["shield"] != "learned" or summary["proposals"] not in PROPOSER_NODES:
        raise SystemExit(f"{path}: needs a learned-shield row behind "
                         f"{' or '.join(PROPOSER_NODES)}")
    started = time.monotonic()
    episodes: list[Episode] = []
    for env in range(min(EVALUATION_ENVS, summary["episodes"])):
        count = len(range(env, summary["episodes"], EVALUATION_ENVS))
        played = run_bridge(row.checkpoint, summary, summary["seed"] + env, count)
        episodes += [Episode(record["success"], record["steps"], record["violations"],
                             record["return"], index=env + k * EVALUATION_ENVS)
                     for k, record in enumerate(played)]
    realtime = {key: summary[key] for key in (
        "task", "algorithm", "steps_trained", "editor_inputs", "seed", "proposals", "shield",
        "gate_threshold", "held_out_block")}
    realtime.update(summarize(episodes), pipeline=f"realtime ROS 2 ({PARAMS})",
                    wall_seconds=round(time.monotonic() - started))
    # The bridge's summaries hold no goal distances: stuck episodes are not measured here.
    realtime["stuck_episodes"] = None
    out = path.with_name(f"{path.stem}-realtime.json")
    command = f"python bench/realtime_pipeline.py {relative_to_checkout(path.resolve())}"
    save_row(out, make_row(command, REPOSITORY / row.checkpoint, realtime, episodes, None))
    for name, measured in (("in process, lockstep", summary), ("realtime ROS 2", realtime)):
        successes = round(measured["success_rate"] * measured["episodes"])
        low, high = wilson_interval(successes, measured["episodes"])
        print(f"{summary['task']} {summary['proposals']} -> editor, {name}: success "
              f"{measured['success_rate']:.2f} ({low:.2f}-{high:.2f}), "
              f"{measured['violations']} violating steps in {measured['violating_episodes']} "
              f"of {measured['episodes']} episodes, {1000 * measured['violation_rate']:.2f} "
              f"per 1,000 steps")
    print(out)


def run_bridge(checkpoint: str, summary: dict, seed: int, count: int) -> list[dict]:
    """`count` episodes from generator `seed` through the three nodes; the bridge's
    episode summaries."""
    task = summary["task"]
    remap = ["-r", "cmd_vel_proposal:=cmd_vel_smoothed"]
    common = ["--ros-args", "--params-file", PARAMS, "-p", f"task:={task}"]
    editor = ["safety_editor", *common, "-p", f"checkpoint:={checkpoint}", *remap]
    proposer = [PROPOSER_NODES[summary["proposals"]], *common, *remap] + (
        ["-p", f"checkpoint:={checkpoint}"] if summary["proposals"] == "policy" else [])
    bridge = ["sim_bridge", *common, "-p", f"seed:={seed}", "-p", f"max_episodes:={count}"]
    # The task's longest episode at the control rate, with slack.
    episode_seconds = 1.5 * EPISODE_STEPS * contract.layout_for_task(task).robot_spec.control_dt
    bin_dir = Path(sys.executable).parent
    processes: list[subprocess.Popen] = []
    # The bridge logs each episode's summary: read from its log, none is missed (a topic
    # subscription loses what the bridge publishes before discovery has matched it).
    with tempfile.TemporaryFile("w+") as bridge_log:

        def start(command: list[str], log=subprocess.DEVNULL) -> None:
            processes.append(subprocess.Popen([str(bin_dir / command[0]), *command[1:]],
                                              cwd=REPOSITORY, stdout=log, stderr=log))

        def played() -> list[dict]:
            bridge_log.seek(0)
            return [json.loads(line.split("episode ", 1)[1]) for line in bridge_log
                    if "]: episode {" in line]

        try:
            start(editor)
            start(proposer)
            wait_for_pipeline()  # the world last: its clock starts with it
            start(bridge, bridge_log)
            deadline = time.monotonic() + STARTUP_SECONDS + count * episode_seconds
            while len(played()) < count and time.monotonic() < deadline:
                time.sleep(0.5)
        finally:
            for process in processes:
                process.terminate()
            for process in processes:
                process.wait(timeout=20)
        episodes = played()
    if len(episodes) < count:
        raise SystemExit(f"seed {seed}: {len(episodes)} of {count} episodes before the deadline")
    return episodes[:count]


def wait_for_pipeline() -> None:
    """Until editor (cmd_vel) and proposer (cmd_vel_smoothed) publish, or STARTUP_SECONDS."""
    node = rclpy.create_node("realtime_pipeline_probe")
    deadline = time.monotonic() + STARTUP_SECONDS
    while time.monotonic() < deadline and not (
        node.count_publishers("cmd_vel") and node.count_publishers("cmd_vel_smoothed")
    ):
        rclpy.spin_once(node, timeout_sec=0.1)
    node.destroy_node()


if __name__ == "__main__":
    main()
