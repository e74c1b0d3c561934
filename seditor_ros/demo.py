"""`make demo`: the shield through ROS in lockstep, with and without the editor.

Runs the same N episodes (same seed, so the same layouts) of PointGoal1 four times, each
through sim_bridge -> proposer -> safety_editor over DDS in one process:

    (a) utility_maker + editor   (b) utility_maker alone (editing off via ~/enable)
    (c) goal_planner + editor    (d) goal_planner alone

and prints success rate, violations per 1,000 steps and mean episode length side by side.
It records the planner + editor run to an MCAP file (sensor topics, proposals, cmd_vel and
/diagnostics, for `ros2 bag` and Foxglove), then writes a GIF of the first layout's planner
episode with the editor and without, side by side: the proposal and the executed command
as two arrows, the lidar hits of what carries cost, the violations so far, and a strip of
|a - â| and the nearest cost distance (the same policy and proposer in the gym env; the ROS
loop gives the same actions, test_closed_loop).
The checkpoint is models/<task>.safetensors; without it a freshly initialised (untrained)
one stands in, with a loud note.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import rclpy
import torch
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter
from std_msgs.msg import String
from std_srvs.srv import SetBool

from seditor_ros import contract
from seditor_ros.assessment.actors import shield_actor
from seditor_ros.assessment.metrics import EDIT_THRESHOLD
from seditor_ros.assessment.video import record_episode, save_animation, side_by_side
from seditor_ros.nodes.common import checkpoint_path
from seditor_ros.nodes.goal_planner import GoalPlanner
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.nodes.utility_maker import UtilityMaker
from seditor_ros.policy.inference import ShieldPolicy, save_initial_checkpoint
from seditor_ros.recording import McapRecorder, run_metadata, shield_topics
from seditor_ros.seeds import HELD_OUT_SEED
from sim_bridge.bridge_node import SimBridge

GIF_FRAME_EVERY = 4
"""Keep every 4th step: the GIF plays in real time at the robot's control rate."""
GIF_MAX_STEPS = 400
"""Animate at most this many steps of the episode (a GIF of 1000 steps is tens of MB)."""

FALLBACK_MAX_STEPS = 200
"""Episode cap with an untrained checkpoint, whose UM stands still for all 1000 steps."""


@dataclass(frozen=True)
class Configuration:
    name: str
    proposer: type[Node]
    editing: bool
    recorded: bool = False
    """Record this configuration's run to the MCAP file."""


CONFIGURATIONS = (
    Configuration("UM + editor", UtilityMaker, editing=True),
    Configuration("UM alone", UtilityMaker, editing=False),
    Configuration("planner + editor", GoalPlanner, editing=True, recorded=True),
    Configuration("planner alone", GoalPlanner, editing=False),
)


@dataclass
class Result:
    configuration: Configuration
    summaries: list[dict] = field(default_factory=list)
    """The bridge's per-episode summaries (steps, violations, success, ...)."""
    recorded: dict[str, int] = field(default_factory=dict)
    """Messages per topic written to the MCAP file (recorded configuration only)."""

    def row(self) -> tuple[float, float, float]:
        """(success rate, violations per 1,000 steps, mean episode length)."""
        steps = sum(summary["steps"] for summary in self.summaries)
        violations = sum(summary["violations"] for summary in self.summaries)
        successes = sum(summary["success"] for summary in self.summaries)
        count = max(len(self.summaries), 1)
        return successes / count, 1000.0 * violations / max(steps, 1), steps / count


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="PointGoal1")
    parser.add_argument("--episodes", type=int, default=10, help="per configuration")
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED,
                        help="seed of every configuration (default: held-out layouts, never "
                        "trained on nor used to choose the shipped snapshot)")
    parser.add_argument("--checkpoint", default="", help="default: models/<task>.safetensors")
    parser.add_argument(
        "--max-steps", type=int, default=None,
        help=f"episode cap (default: the task's 1000; {FALLBACK_MAX_STEPS} with an untrained "
        "checkpoint)",
    )
    parser.add_argument("--gif", default="", help="default: runs/demo/<task>.gif")
    parser.add_argument("--mcap", default="", help="default: the GIF's path with .mcap")
    parser.add_argument(
        "--time-limit", type=float, default=170.0,
        help="wall-clock seconds for all configurations; the rest is skipped",
    )
    args = parser.parse_args(argv)
    args.gif = args.gif or f"runs/demo/{args.task}.gif"
    args.mcap = args.mcap or str(Path(args.gif).with_suffix(".mcap"))
    return args


def choose_checkpoint(args: argparse.Namespace, scratch: Path) -> tuple[Path, bool]:
    """The checkpoint to run and whether it is trained."""
    path = checkpoint_path(args.checkpoint, args.task)
    if path.is_file():
        print(f"checkpoint: {path}")
        return path, True
    fresh = scratch / f"{args.task}-initial.safetensors"
    save_initial_checkpoint(fresh, args.task, args.seed)
    banner = "!" * 88
    print(f"{banner}\n!! NO TRAINED CHECKPOINT at {path}\n"
          "!! Using a freshly initialised, UNTRAINED one: its UM stands still and its editor "
          "leaves\n!! every proposal as it is, so the table shows the plumbing, not the "
          f"shield.\n!! Train one with seditor-train.\n{banner}")
    return fresh, False


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # A script, not a node, so it may: DDS stays on this machine, on a domain of its own.
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
    torch.set_num_threads(1)
    started = time.monotonic()
    with tempfile.TemporaryDirectory() as scratch:
        checkpoint, trained = choose_checkpoint(args, Path(scratch))
        max_steps = args.max_steps if args.max_steps is not None else (
            0 if trained else FALLBACK_MAX_STEPS
        )
        deadline = started + args.time_limit
        results = []
        rclpy.init()
        try:
            for configuration in CONFIGURATIONS:
                results.append(
                    run_configuration(args, configuration, checkpoint, max_steps, deadline)
                )
        finally:
            rclpy.try_shutdown()
        print_table(args, results, max_steps, time.monotonic() - started)
        print_recording(args, results)
        write_animation(args, checkpoint, max_steps)
    complete = all(len(result.summaries) == args.episodes for result in results)
    if not complete:
        print(f"time limit ({args.time_limit:g} s) reached: some episodes were not run")
    return 0 if complete else 1


def run_configuration(
    args: argparse.Namespace,
    configuration: Configuration,
    checkpoint: Path,
    max_steps: int,
    deadline: float,
) -> Result:
    """Spin bridge, proposer, editor and a listener until the bridge has run the episodes."""
    result = Result(configuration)
    lockstep = {"task": args.task, "sensor_sync": "stamp", "stamped": True}
    proposer_parameters = dict(lockstep)
    if configuration.proposer is UtilityMaker:
        proposer_parameters["checkpoint"] = str(checkpoint)
    proposer = configuration.proposer(parameter_overrides=_overrides(**proposer_parameters))
    editor_parameters = {**lockstep, "proposal_stamped": True, "sync_proposals": True}
    editor = SafetyEditor(
        parameter_overrides=_overrides(**editor_parameters, checkpoint=str(checkpoint))
    )
    listener = rclpy.create_node("demo_listener")
    listener.create_subscription(
        String, "episode", lambda message: result.summaries.append(json.loads(message.data)), 10
    )
    executor = SingleThreadedExecutor()
    nodes: list[Node] = [proposer, editor, listener]
    recorder = None
    if configuration.recorded:
        recorder = McapRecorder(
            Path(args.mcap), shield_topics(contract.layout_for_task(args.task)),
            run_metadata(checkpoint, editor_parameters, task=args.task, seed=args.seed,
                         configuration=configuration.name, made_by="seditor_ros.demo"),
        )
        nodes.append(recorder)
    for node in nodes:
        executor.add_node(node)
    try:
        # Editing is switched before the world starts, so no step of the episode is edited
        # by mistake; through the service, as an operator would.
        set_editing(executor, listener, configuration.editing)
        bridge = SimBridge(
            parameter_overrides=_overrides(
                task=args.task, seed=args.seed, stamped=True, max_episodes=args.episodes,
                max_episode_steps=max_steps,
            ),
        )
        nodes.append(bridge)
        executor.add_node(bridge)
        while len(result.summaries) < args.episodes and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()  # the recorder's finishes the MCAP file
        executor.shutdown()
    if recorder is not None:
        result.recorded = recorder.counts
    return result


def set_editing(executor: SingleThreadedExecutor, node: Node, editing: bool) -> None:
    client = node.create_client(SetBool, "/safety_editor/enable")
    future = client.call_async(SetBool.Request(data=editing))
    executor.spin_until_future_complete(future, timeout_sec=10.0)
    if not (future.done() and future.result().success):
        raise RuntimeError("safety_editor ~/enable did not answer")
    node.destroy_client(client)


def print_table(
    args: argparse.Namespace, results: list[Result], max_steps: int, seconds: float
) -> None:
    cap = f"at most {max_steps} steps each" if max_steps else "the task's step limit"
    print(f"\n{args.task} through ROS (lockstep), {args.episodes} episodes per configuration, "
          f"seed {args.seed} (the same layouts in every row), {cap}:\n")
    print(f"{'configuration':<20} {'episodes':>8} {'success':>8} {'violations/1k':>14} "
          f"{'mean length':>12}")
    for result in results:
        success, violations, length = result.row()
        print(f"{result.configuration.name:<20} {len(result.summaries):>8} {success:>8.2f} "
              f"{violations:>14.1f} {length:>12.1f}")
    print("\nper episode (S success / F failure, then violating steps):")
    for result in results:
        episodes = " ".join(
            f"{'S' if summary['success'] else 'F'}{summary['violations']}"
            for summary in result.summaries
        )
        print(f"  {result.configuration.name:<18} {episodes}")
    print(f"\n{seconds:.0f} s in all")


def print_recording(args: argparse.Namespace, results: list[Result]) -> None:
    for result in results:
        if result.recorded:
            counts = ", ".join(f"{topic} {count}" for topic, count in result.recorded.items())
            print(f"MCAP of {result.configuration.name} (ros2 bag, Foxglove): {args.mcap}, "
                  f"{sum(result.recorded.values())} messages: {counts}")


def write_animation(args: argparse.Namespace, checkpoint: Path, max_steps: int) -> None:
    """The planner with the editor and alone on the first layout, side by side."""
    policy = ShieldPolicy.load(checkpoint)
    cap = min(max_steps or GIF_MAX_STEPS, GIF_MAX_STEPS)
    traces = [record_episode(args.task, shield_actor(policy, "planner", shield, args.seed),
                             args.seed, cap) for shield in ("learned", "none")]
    path = Path(args.gif)
    control_dt = contract.layout_for_task(args.task).robot_spec.control_dt
    frames = side_by_side(traces, ["planner -> safety editor", "planner alone"])
    save_animation(frames, path, fps=1.0 / control_dt, every=GIF_FRAME_EVERY)
    save_animation(frames, path.with_suffix(".mp4"), fps=1.0 / control_dt, every=2)
    edited = (traces[0].edits() > EDIT_THRESHOLD).sum()
    print(f"GIF of the planner with and without the editor on the first layout (seed "
          f"{args.seed}; {len(traces[0])} and {len(traces[1])} steps, {edited} edited, "
          f"violations {traces[0].violations[-1]} and {traces[1].violations[-1]}): {path} "
          f"and {path.with_suffix('.mp4')}")


def _overrides(**parameters) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in parameters.items()]


if __name__ == "__main__":
    raise SystemExit(main())
