"""Make test/data/editor_replay.mcap, the recorded run test_recording.py replays.

    .venv/bin/python test/data/make_editor_replay.py

Two PointGoal1 episodes from seed 24 (93 and 78 steps, both reach the goal) of sim_bridge
-> goal_planner -> safety_editor (the shipped checkpoint) in stamped lockstep, recorded
with every sensor topic, the proposals, the commands and /diagnostics (about 100 kB). The
planner drives past hazards; the editor changes 29 of the 171 proposals by more than 0.1
and leaves 142 exactly alone; the second episode restarts the stamps and the frame stack.
Run it again when the shipped checkpoint or the editor's behaviour changes on purpose;
the file's metadata record says what it was made with.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import rclpy
import torch
from rclpy.executors import SingleThreadedExecutor
from rclpy.parameter import Parameter
from std_msgs.msg import String

from seditor_ros import contract
from seditor_ros.nodes.common import checkpoint_path
from seditor_ros.nodes.goal_planner import GoalPlanner
from seditor_ros.nodes.safety_editor import SafetyEditor
from seditor_ros.recording import McapRecorder, run_metadata, shield_topics
from sim_bridge.bridge_node import SimBridge

OUTPUT = Path(__file__).with_name("editor_replay.mcap")
TASK, SEED, EPISODES, MAX_STEPS = "PointGoal1", 24, 2, 150
LOCKSTEP = {"task": TASK, "sensor_sync": "stamp", "stamped": True}
EDITOR_PARAMETERS = {
    **LOCKSTEP, "proposal_stamped": True, "sync_proposals": True,
    # The replay checks the edits, not the fail-safe: a loaded test machine that stalls
    # the loop for a few hundred ms must not turn a proposal into a fail-safe zero.
    "sensor_timeout": 5.0, "proposal_timeout": 5.0,
}


def main() -> None:
    os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
    torch.set_num_threads(1)  # as the nodes run (common.run_node)
    checkpoint = checkpoint_path("", TASK)
    metadata = run_metadata(
        checkpoint, EDITOR_PARAMETERS, task=TASK, seed=SEED, episodes=EPISODES,
        max_steps=MAX_STEPS, made_by="test/data/make_editor_replay.py",
    )
    rclpy.init()
    executor = SingleThreadedExecutor()
    episodes: list[str] = []
    nodes = [
        McapRecorder(OUTPUT, shield_topics(contract.layout_for_task(TASK)), metadata),
        GoalPlanner(parameter_overrides=_overrides(LOCKSTEP)),
        SafetyEditor(parameter_overrides=_overrides(
            {**EDITOR_PARAMETERS, "checkpoint": str(checkpoint)}
        )),
    ]
    listener = rclpy.create_node("episode_listener")
    listener.create_subscription(String, "episode", lambda message: episodes.append(message.data),
                                 10)
    nodes.append(listener)
    # The bridge last, so it starts once the others listen.
    nodes.append(SimBridge(parameter_overrides=_overrides({
        "task": TASK, "seed": SEED, "stamped": True, "max_episodes": EPISODES,
        "max_episode_steps": MAX_STEPS,
    })))
    for node in nodes:
        executor.add_node(node)
    deadline = time.monotonic() + 120.0
    while len(episodes) < EPISODES and time.monotonic() < deadline:
        executor.spin_once(timeout_sec=0.05)
    drain = time.monotonic() + 0.5  # the last command reaches the recorder too
    while time.monotonic() < drain:
        executor.spin_once(timeout_sec=0.05)
    counts = dict(nodes[0].counts)
    for node in nodes:
        executor.remove_node(node)
        node.destroy_node()  # the recorder's finishes the file
    rclpy.shutdown()
    if len(episodes) < EPISODES:
        raise SystemExit(f"only {len(episodes)} of {EPISODES} episodes ended within 120 s")
    print(f"{OUTPUT} ({OUTPUT.stat().st_size / 1e3:.0f} kB)\nepisodes: {episodes}\n{counts}")


def _overrides(parameters: dict) -> list[Parameter]:
    return [Parameter(name, value=value) for name, value in parameters.items()]


if __name__ == "__main__":
    main()
