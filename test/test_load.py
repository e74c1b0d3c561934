"""Load: the editor in its own process under a proposal flood (10 kHz for 5 s, paced by
the publishing loop) with sensor sets at 500 Hz. It stays alive, its
memory stays bounded (RSS growth <= 10 MB), it keeps editing at least at the control rate,
and the last command wins."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from diagnostic_msgs.msg import DiagnosticArray
from geometry_msgs.msg import Twist, Vector3
from std_srvs.srv import SetBool
from test_nodes_support import RosHarness, SensorSource, random_checkpoint, random_readings

from seditor_ros import contract

LAYOUT = contract.layout_for_task("PointGoal1")
FLOOD_SECONDS = 5.0
SENSOR_PERIOD = 0.002
PROPOSAL_PERIOD = 0.0001
RSS_GROWTH_LIMIT_KB = 10_000


def rss_kb(pid: int) -> int:
    for line in Path(f"/proc/{pid}/status").read_text().splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for {pid}")


def test_a_proposal_flood_leaves_the_editor_alive_bounded_and_last_command_winning(
    tmp_path, capsys
) -> None:
    checkpoint = random_checkpoint(tmp_path)
    process = subprocess.Popen(
        [sys.executable, "-m", "seditor_ros.nodes.safety_editor", "--ros-args",
         "-p", f"checkpoint:={checkpoint}", "-p", "sensor_sync:=latest"],
        stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
    )
    ros = RosHarness()
    try:
        helper = ros.helper_node()
        source = SensorSource(helper, LAYOUT)
        proposals = helper.create_publisher(Twist, "cmd_vel_proposal", 100)
        commands: list[Twist] = []
        helper.create_subscription(Twist, "cmd_vel", commands.append, 100)
        counters: dict[str, int] = {}
        helper.create_subscription(DiagnosticArray, "/diagnostics", lambda array: counters.update(
            {value.key: int(value.value) for status in array.status for value in status.values
             if value.key in ("edits", "stale_proposals_dropped")}), 10)
        readings = random_readings(LAYOUT, np.random.default_rng(0))

        def drive(seconds: float, forward: float) -> int:
            """A proposal every 0.1 ms and a sensor set every 2 ms."""
            sent, next_sensors = 0, 0.0
            start = time.monotonic()
            deadline = start + seconds
            message = Twist(linear=Vector3(x=forward), angular=Vector3(z=0.2))
            while (now := time.monotonic()) < deadline:
                if now >= next_sensors:
                    source.publish(readings)
                    next_sensors = now + SENSOR_PERIOD
                    ros.spin_for(0.0)
                if now >= start + sent * PROPOSAL_PERIOD:
                    proposals.publish(message)
                    sent += 1
            return sent

        assert ros.spin_until(lambda: proposals.get_subscription_count() > 0, 30.0)
        drive(2.0, 0.3)  # warm up: imports, first allocations, DDS discovery
        assert ros.spin_until(lambda: commands, 10.0), "the editor never answered"
        assert ros.spin_until(lambda: "edits" in counters, 10.0)
        before, edits_before = rss_kb(process.pid), counters["edits"]
        sent = drive(FLOOD_SECONDS, 0.3)
        ros.spin_for(1.0)  # the editor's next diagnostics (2 Hz) carry its counters
        growth = rss_kb(process.pid) - before
        edits = counters["edits"] - edits_before
        assert process.poll() is None, "the editor died under load"
        assert growth <= RSS_GROWTH_LIMIT_KB, f"RSS grew {growth} kB"
        # Flooded, it still edits at least at the robot's control rate (a command per 20 ms).
        control_rate = 1.0 / LAYOUT.robot_spec.control_dt
        assert edits >= control_rate * FLOOD_SECONDS, f"only {edits} edits during the flood"

        # Last command wins: switch to pass-through, send one distinct proposal at rest.
        client = helper.create_client(SetBool, "/safety_editor/enable")
        assert client.wait_for_service(timeout_sec=10.0)
        future = client.call_async(SetBool.Request(data=False))
        assert ros.spin_until(future.done, 10.0)
        final = Twist(linear=Vector3(x=0.123), angular=Vector3(z=-0.4))

        def answered_last() -> bool:
            source.publish(readings)
            proposals.publish(final)
            return bool(commands) and commands[-1].linear.x == contract.action_to_velocity(
                "point", contract.velocity_to_action("point", 0.123, -0.4))[0]

        assert ros.spin_until(answered_last, 10.0)
        with capsys.disabled():
            print(f"\nload: {sent / FLOOD_SECONDS:.0f} proposals/s offered for "
                  f"{FLOOD_SECONDS:g} s, {edits / FLOOD_SECONDS:.0f} edits/s, "
                  f"{counters.get('stale_proposals_dropped', 0)} stale proposals dropped, "
                  f"RSS {before} kB -> +{growth} kB")
    finally:
        ros.close()
        process.terminate()
        process.communicate(timeout=20)
