"""`make demo`: sim_bridge -> utility_maker -> safety_editor in lockstep, in one process.

Runs a few PointGoal1 episodes with the best checkpoint available (the shipped
models/PointGoal1.safetensors, else a freshly initialised one), prints each episode's
success and cost violations, and writes a GIF of the first episode.
"""

from __future__ import annotations

import argparse
import json
import os
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
import torch
from PIL import Image
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import String

from seditor_ros.nodes.common import checkpoint_path
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.nodes.utility_maker import UtilityMaker
from seditor_ros.policy.inference import save_initial_checkpoint
from sim_bridge.bridge_node import SimBridge

GIF_FRAME_EVERY = 4
"""Keep every 4th step (80 ms of sim time per frame): the GIF plays in real time."""


def parse_args(argv: list[str] | None) -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="PointGoal1")
    parser.add_argument("--episodes", type=int, default=3)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checkpoint", default="", help="default: models/<task>.safetensors")
    parser.add_argument("--gif", default="", help="default: runs/demo/<task>.gif")
    parser.add_argument("--time-limit", type=float, default=110.0, help="wall-clock seconds")
    return parser.parse_args(argv)


def choose_checkpoint(args: argparse.Namespace, scratch: Path) -> Path:
    path = checkpoint_path(args.checkpoint, args.task)
    if path.is_file():
        print(f"checkpoint: {path}")
        return path
    fresh = scratch / f"{args.task}-initial.safetensors"
    save_initial_checkpoint(fresh, args.task, args.seed)
    print(f"checkpoint: none at {path}; using a freshly initialised (untrained) one")
    return fresh


def main(argv: list[str] | None = None) -> int:
    args = parse_args(argv)
    # A script, not a node, so it may: DDS stays on this machine, on a domain of its own.
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
    torch.set_num_threads(1)
    gif_path = Path(args.gif or f"runs/demo/{args.task}.gif")
    with tempfile.TemporaryDirectory() as scratch:
        checkpoint = choose_checkpoint(args, Path(scratch))
        rclpy.init()
        try:
            summaries, frames = run_episodes(args, checkpoint)
        finally:
            rclpy.try_shutdown()
    for summary in summaries:
        print(
            f"episode {summary['episode']}: success={summary['success']} "
            f"violations={summary['violations']} steps={summary['steps']} "
            f"return={summary['return']:.2f}"
        )
    if frames:
        gif_path.parent.mkdir(parents=True, exist_ok=True)
        images = [Image.fromarray(frame) for frame in frames]
        images[0].save(
            gif_path, save_all=True, append_images=images[1:], loop=0,
            duration=round(1000 * GIF_FRAME_EVERY * 0.02),
        )
        print(f"GIF of episode 1 ({len(frames)} frames): {gif_path}")
    return 0 if len(summaries) == args.episodes else 1


def run_episodes(args: argparse.Namespace, checkpoint: Path) -> tuple[list[dict], list]:
    """Spin the three nodes until the bridge has run `args.episodes` episodes."""
    parameters = {"task": args.task, "checkpoint": str(checkpoint)}
    bridge = SimBridge(
        render_mode="rgb_array",
        parameter_overrides=_overrides(
            task=args.task, seed=args.seed, stamped=True, max_episodes=args.episodes
        ),
    )
    proposer = UtilityMaker(parameter_overrides=_overrides(**parameters, stamped=True))
    editor = SafetyEditor(parameter_overrides=_overrides(
        **parameters, stamped=True, proposal_stamped=True, sync_proposals=True
    ))
    summaries: list[dict] = []
    listener = rclpy.create_node("demo_listener")
    listener.create_subscription(
        String, "episode", lambda message: summaries.append(json.loads(message.data)), 10
    )
    frames: list[np.ndarray] = [bridge.env.render()]

    def record_frame() -> None:
        if bridge.episode == 0 and bridge.episode_steps % GIF_FRAME_EVERY == 0:
            frames.append(bridge.env.render())

    bridge.step_observers.append(record_frame)
    executor = SingleThreadedExecutor()
    nodes = [bridge, proposer, editor, listener]
    for node in nodes:
        executor.add_node(node)
    deadline = time.monotonic() + args.time_limit
    try:
        while len(summaries) < args.episodes and time.monotonic() < deadline:
            executor.spin_once(timeout_sec=0.05)
    finally:
        for node in nodes:
            executor.remove_node(node)
            node.destroy_node()
        executor.shutdown()
    return summaries, frames


def _overrides(**parameters) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in parameters.items()]


if __name__ == "__main__":
    raise SystemExit(main())
