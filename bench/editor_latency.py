"""safety_editor latency: SE inference per message, and proposal -> cmd_vel over DDS.

Prints (measured, never asserted; targets: the editor's p50 at most 0.3 ms and its p99 at
most 0.5 ms above the bare relay's of the same run at 50 and 500 Hz, and 1 kHz of proposals
with none dropped; `--json` prints every figure and the targets as JSON at the end):

1. SE inference (ShieldPolicy.edit, one torch thread) p50/p99 over many random inputs.
2. This host's floor: how late a sleeping process wakes up (sleep overshoot), and the same
   proposal -> cmd_vel round trip through a bare rclpy relay (its own process, the
   editor's QoS, no policy). No node on this host can beat these figures.
3. The editor as its own process (`python -m seditor_ros.nodes.safety_editor`), fed sensor
   sets at 50 Hz; TwistStamped proposals at 50 Hz, then at rising rates. Each cmd_vel
   echoes its proposal's stamp, so every command is matched to its proposal:
   end-to-end latency = cmd_vel received - proposal published (same clock, this process).
   A rate is sustained when every proposal got its command.

    .venv/bin/python bench/editor_latency.py
    .venv/bin/python bench/editor_latency.py --rates 50 500 1000 --seconds 2
    .venv/bin/python bench/editor_latency.py --sensor-sync stamp   # frames per stamped set
    .venv/bin/python bench/editor_latency.py --no-baseline         # the editor only
    .venv/bin/python bench/editor_latency.py --seconds 8 --rates 50 500 1000 --json
    .venv/bin/python bench/editor_latency.py --no-baseline --rates 500 --profile /tmp/editor.prof
"""

from __future__ import annotations

import argparse
import json
import os
import pstats
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import rclpy
import torch
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import TwistStamped
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node

from seditor_ros import contract
from seditor_ros.assessment.results import save_bench_table
from seditor_ros.nodes.command_shield import COMMAND_QOS, PROPOSAL_QUEUE_DEPTH
from seditor_ros.nodes.common import checkpoint_path, run_node
from seditor_ros.nodes.conversions import (
    ns_to_stamp,
    sensor_messages,
    sensor_topic_types,
    stamp_to_ns,
)
from seditor_ros.policy.inference import ShieldPolicy, save_initial_checkpoint
from sim_bridge.world import SafetyGymEnv

SENSOR_RATE = 50.0


TARGET_P50_OVER_RELAY_MS = 0.3
TARGET_P99_OVER_RELAY_MS = 0.5
TARGET_RATES = (50.0, 500.0)
"""Rates at which the editor's p50 and p99 are held against the relay's (issue 10)."""
TARGET_SUSTAINED_RATE = 1000.0
"""Proposal rate the editor must sustain with none dropped."""


def percentiles(seconds: list[float]) -> dict[str, float]:
    p50, p99, worst = np.percentile(np.asarray(seconds) * 1e3, [50, 99, 100])
    return {"p50_ms": float(p50), "p99_ms": float(p99), "max_ms": float(worst)}


def describe(figures: dict[str, float]) -> str:
    return (f"p50 {figures['p50_ms']:.3f} ms  p99 {figures['p99_ms']:.3f} ms  "
            f"max {figures['max_ms']:.3f} ms")


def bench_inference(policy: ShieldPolicy, iterations: int) -> dict[str, float]:
    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    observations = rng.normal(size=(64, policy.editor_layout.stacked_dim)).astype(np.float32)
    proposals = rng.uniform(-1, 1, (64, 2)).astype(np.float32)
    for index in range(100):  # warm-up
        policy.edit(observations[index % 64], proposals[index % 64])
    durations = []
    for index in range(iterations):
        start = time.perf_counter()
        policy.edit(observations[index % 64], proposals[index % 64])
        durations.append(time.perf_counter() - start)
    figures = percentiles(durations)
    print(f"SE inference ({iterations} edits, 1 thread): {describe(figures)}")
    return figures


def bench_wakeup(seconds: float, period: float = 0.002) -> dict[str, float]:
    """How late this host wakes a process sleeping `period` (VM vCPU scheduling shows here)."""
    lateness = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end:
        start = time.perf_counter()
        time.sleep(period)
        lateness.append(time.perf_counter() - start - period)
    p99, p999, worst = np.percentile(np.asarray(lateness) * 1e3, [99, 99.9, 100])
    print(f"host floor: wake-up lateness after a {period * 1e3:g} ms sleep ({len(lateness)} "
          f"sleeps): p99 {p99:.3f} ms  p99.9 {p999:.3f} ms  max {worst:.3f} ms")
    return {"p99_ms": float(p99), "p99.9_ms": float(p999), "max_ms": float(worst)}


def make_relay() -> Node:
    """The transport baseline: cmd_vel_proposal -> cmd_vel unchanged, the editor's QoS."""
    node = rclpy.create_node("latency_relay")
    publisher = node.create_publisher(TwistStamped, "cmd_vel", COMMAND_QOS)
    node.create_subscription(
        TwistStamped, "cmd_vel_proposal", publisher.publish, PROPOSAL_QUEUE_DEPTH
    )
    return node


class EditorClient:
    """Publishes sensor sets (from a real env) and stamped proposals, matches the cmd_vel."""

    def __init__(self, task: str) -> None:
        self.node = rclpy.create_node("editor_latency_bench")
        self.env = SafetyGymEnv(task)
        self.env.reset(seed=0)
        self.layout = self.env.layout
        self.sensor_publishers = {
            name: self.node.create_publisher(message_type, name, 10)
            for name, message_type in sensor_topic_types(self.layout).items()
        }
        self.proposals = self.node.create_publisher(TwistStamped, "cmd_vel_proposal", 100)
        self.node.create_subscription(TwistStamped, "cmd_vel", self.on_command, 100)
        self.edits: int | None = None
        """The editor's own count of edits (from /diagnostics): tells input from output drops."""
        self.node.create_subscription(DiagnosticArray, "/diagnostics", self.on_diagnostics, 10)
        self.executor = SingleThreadedExecutor()
        self.executor.add_node(self.node)
        self.sent: dict[int, float] = {}
        self.latencies: dict[int, float] = {}
        self.sequence = 0
        self.sensor_step = 0

    def on_command(self, message: TwistStamped) -> None:
        received = time.perf_counter()
        key = stamp_to_ns(message.header.stamp)
        if key in self.sent and key not in self.latencies:  # not a fail-safe zero
            self.latencies[key] = received - self.sent[key]

    def on_diagnostics(self, array: DiagnosticArray) -> None:
        for status in array.status:
            for value in status.values:
                if value.key == "edits":
                    self.edits = int(value.value)

    def publish_sensors(self) -> None:
        self.sensor_step += 1
        stamp = ns_to_stamp(self.sensor_step * 20_000_000)
        messages = sensor_messages(self.layout, self.env.readings(), (0.0, 0.0, 0.0), stamp)
        for name, message in messages.items():
            self.sensor_publishers[name].publish(message)

    def publish_proposal(self) -> int:
        self.sequence += 1
        message = TwistStamped()
        message.header.stamp = ns_to_stamp(self.sequence)  # an id the editor echoes back
        message.twist.linear.x, message.twist.angular.z = 0.3, 0.5
        self.sent[self.sequence] = time.perf_counter()
        self.proposals.publish(message)
        return self.sequence

    def run(self, rate: float, seconds: float) -> tuple[int, list[float]]:
        """Proposals at `rate` Hz for `seconds`; returns (sent, latencies of matched)."""
        first = self.sequence + 1
        start = time.perf_counter()
        next_proposal = next_sensors = start
        end = start + seconds
        while time.perf_counter() < end:
            now = time.perf_counter()
            if now >= next_sensors:
                self.publish_sensors()
                next_sensors += 1.0 / SENSOR_RATE
            if now >= next_proposal:
                self.publish_proposal()
                next_proposal += 1.0 / rate
            # Sleep in the wait set until the next publication: no busy loop stealing the
            # editor's CPU.
            wake = min(next_sensors, next_proposal, end)
            self.executor.spin_once(timeout_sec=max(0.0, wake - time.perf_counter()))
        drain = time.perf_counter() + 1.0  # and a diagnostics period (0.5 s)
        while time.perf_counter() < drain:
            self.executor.spin_once(timeout_sec=0.01)
        keys = range(first, self.sequence + 1)
        return len(keys), [self.latencies[key] for key in keys if key in self.latencies]

    def warm_up(self, timeout: float = 30.0) -> None:
        """Until the editor answers (it loads torch and the checkpoint first)."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline and not self.latencies:
            self.run(SENSOR_RATE, 0.2)
        if not self.latencies:
            raise RuntimeError("safety_editor never answered")


def measure(name: str, node_command: list[str], args: argparse.Namespace) -> dict:
    """Start a node process that turns proposals into commands, drive it at each rate;
    per rate: sent, edited (the node's count, if it reports one), dropped, percentiles."""
    process = subprocess.Popen(node_command)
    rclpy.init()
    results: dict = {"rates": {}}
    try:
        client = EditorClient(args.task)
        client.warm_up()
        for rate in args.rates:
            edits_before = client.edits
            sent, latencies = client.run(rate, args.seconds)
            row = {"sent": sent, "dropped": sent - len(latencies)}
            if edits_before is not None:
                row["edited"] = client.edits - edits_before
            row.update(percentiles(latencies) if latencies else {})
            results["rates"][str(int(rate))] = row
            edited = f"{row['edited']} edited, " if "edited" in row else ""
            figures = describe(row) if latencies else "no commands"
            print(f"{name}: proposal -> cmd_vel at {rate:6.0f} Hz: {sent} sent, {edited}"
                  f"{row['dropped']} dropped, {figures}")
        rows = results["rates"]
        sustained = [rate for rate in args.rates if rows[str(int(rate))]["dropped"] == 0]
        results["highest_rate_none_dropped"] = max(sustained, default=None)
        print(f"{name}: highest proposal rate with none dropped: "
              f"{results['highest_rate_none_dropped']} Hz")
    finally:
        rclpy.try_shutdown()
        process.terminate()
        process.wait(timeout=20)
    return results


def targets(relay: dict, editor: dict) -> dict:
    """The editor against the relay of the same run: overheads and whether each target is met."""
    report = {}
    for rate in TARGET_RATES:
        key = str(int(rate))
        ours, bare = editor["rates"].get(key), relay["rates"].get(key)
        if not ours or not bare or "p50_ms" not in ours or "p50_ms" not in bare:
            continue
        p50_over = ours["p50_ms"] - bare["p50_ms"]
        p99_over = ours["p99_ms"] - bare["p99_ms"]
        report[f"{key}_hz"] = {
            "p50_over_relay_ms": p50_over, "p99_over_relay_ms": p99_over,
            "met": p50_over <= TARGET_P50_OVER_RELAY_MS and p99_over <= TARGET_P99_OVER_RELAY_MS,
        }
    sustained = editor["rates"].get(str(int(TARGET_SUSTAINED_RATE)))
    if sustained is not None:
        report[f"{int(TARGET_SUSTAINED_RATE)}_hz_none_dropped"] = sustained["dropped"] == 0
    for name, value in report.items():
        print(f"target {name}: {value}")
    return report


PROFILED = {
    "rclpy executor: wait set and dispatch": "executors.py:_wait_for_ready_callbacks",
    "rclpy: take a message": "take_message",
    "proposal callback (all of it)": "command_shield.py:on_proposal",
    "  SE inference (ShieldPolicy.edit)": "inference.py:edit",
    "  publish cmd_vel": "common.py:publish",
    "  fail-safe evaluation": "command_shield.py:evaluate",
    "sensor callbacks": "sensor_inputs.py:callback",
    "frame timer (latest)": "sensor_inputs.py:_on_control_tick",
}
"""What the profile is summed into: label -> "file:function" (or a built-in's name)."""


def where_the_time_goes(path: str) -> dict[str, float]:
    """Cumulative seconds per part of the editor's process, and the whole profiled time."""
    stats = pstats.Stats(path)
    totals = {label: 0.0 for label in PROFILED}
    for (filename, _, function), (_, _, _, cumulative, _) in stats.stats.items():
        for label, key in PROFILED.items():
            file_part, _, function_part = key.rpartition(":")
            in_file = function == function_part and filename.endswith(file_part)
            if in_file or (not file_part and key in function):
                totals[label] += cumulative
    totals["whole process"] = stats.total_tt
    print(f"where the editor's time goes (cumulative s, profile in {path}):")
    for label, seconds in totals.items():
        print(f"  {label:42s} {seconds:8.3f}")
    return totals


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="PointGoal1")
    parser.add_argument("--checkpoint", default="", help="default: models/<task>.safetensors")
    parser.add_argument("--iterations", type=int, default=5000)
    parser.add_argument("--seconds", type=float, default=3.0, help="per proposal rate")
    parser.add_argument("--rates", type=float, nargs="+", default=[50, 200, 500, 1000, 2000])
    parser.add_argument(
        "--sensor-sync", default="latest", choices=["latest", "stamp"],
        help="the editor's sensor_sync (latest: its default, frames at 50 Hz from a timer)",
    )
    parser.add_argument(
        "--no-baseline", action="store_true", help="skip the host floor and the bare relay"
    )
    parser.add_argument("--json", action="store_true", help="print every figure as JSON last")
    parser.add_argument("--record", type=Path, metavar="TABLE.json",
                        help="also write the relay and editor rows as a table for seditor-report")
    parser.add_argument(
        "--profile", metavar="PATH",
        help="run the editor's process under cProfile, save the stats to PATH and print where "
             "its time goes (the profiler slows it: latencies of that run are not comparable)",
    )
    parser.add_argument("--serve-relay", action="store_true", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.record and args.no_baseline:
        parser.error("--record compares the editor with the relay: drop --no-baseline")
    os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
    os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))
    if args.serve_relay:  # the baseline's own process (started by this script)
        raise SystemExit(run_node(make_relay))

    with tempfile.TemporaryDirectory() as scratch:
        path = checkpoint_path(args.checkpoint, args.task)
        if not path.is_file():
            path = Path(scratch) / "initial.safetensors"
            save_initial_checkpoint(path, args.task, 0)
        print(f"checkpoint: {path}")
        policy = ShieldPolicy.load(path, contract.layout_for_task(args.task))
        results = {"checkpoint": str(path), "inference": bench_inference(policy, args.iterations)}
        if not args.no_baseline:
            results["host_floor"] = bench_wakeup(args.seconds)
            results["relay"] = measure(
                "bare relay", [sys.executable, __file__, "--serve-relay"], args
            )
        profiler = ["-m", "cProfile", "-o", args.profile] if args.profile else []
        results["editor"] = measure(
            f"safety_editor ({args.sensor_sync})",
            [sys.executable, *profiler, "-m", "seditor_ros.nodes.safety_editor", "--ros-args",
             "-p", f"task:={args.task}", "-p", f"checkpoint:={path}",
             "-p", "stamped:=true", "-p", "proposal_stamped:=true",
             "-p", f"sensor_sync:={args.sensor_sync}",
             "--log-level", "error"],
            args,
        )
        if "relay" in results:
            results["targets"] = targets(results["relay"], results["editor"])
    if args.profile:
        results["profile"] = where_the_time_goes(args.profile)
    if args.json:
        print(json.dumps(results, indent=2))
    if args.record:
        record_table(args, results)


def record_table(args: argparse.Namespace, results: dict) -> None:
    """The relay and the editor per proposal rate, and SE inference, for seditor-report."""
    def cell(row: dict | None) -> str:
        if not row or "p50_ms" not in row:
            return "no commands"
        return (f"p50 {row['p50_ms']:.2f} ms, p99 {row['p99_ms']:.2f} ms, "
                f"{row['dropped']:,} of {row['sent']:,} dropped")

    rows = []
    for rate in args.rates:
        key = str(int(rate))
        relay = results.get("relay", {}).get("rates", {}).get(key)
        rows.append([f"{rate:g} Hz", cell(relay), cell(results["editor"]["rates"].get(key))])
    inference = results["inference"]
    verdicts = results["targets"]
    wanted = [f"{int(rate)}_hz" for rate in TARGET_RATES]
    wanted.append(f"{int(TARGET_SUSTAINED_RATE)}_hz_none_dropped")
    if any(key not in verdicts for key in wanted):
        met = "not measured (run every target rate)"
    else:
        # A rate's verdict is {"met": bool, ...}; the sustained rate's is a bool.
        met = "met" if all(verdicts[key] if isinstance(verdicts[key], bool)
                           else verdicts[key]["met"] for key in wanted) else "not met"
    save_bench_table(
        args.record, __file__, sys.argv[1:],
        f"Proposal → cmd_vel over DDS on localhost, {args.task}'s shipped editor in its own "
        f"process (`sensor_sync: {args.sensor_sync}`, sensors at {SENSOR_RATE:g} Hz) against a "
        f"bare rclpy relay with the same QoS, {args.seconds:g} s per rate; SE inference alone "
        f"p50 {inference['p50_ms']:.2f} ms, p99 {inference['p99_ms']:.2f} ms. The targets "
        f"(p50 at most {TARGET_P50_OVER_RELAY_MS:g} ms and p99 at most "
        f"{TARGET_P99_OVER_RELAY_MS:g} ms above the relay's at 50 and 500 Hz, "
        f"{TARGET_SUSTAINED_RATE:g} Hz with none dropped): {met}.",
        ["proposal rate", "bare relay", "safety_editor"], rows)


if __name__ == "__main__":
    main()
