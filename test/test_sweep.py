"""seditor-sweep end to end on a private local Ray: a two-trial grid whose sweep is kill -9'd
once one trial has finished and the other has checkpointed; no trainer and no Ray process
outlives it; run again, the finished trial is skipped and the other resumes from its
checkpoint, and one table lists both as finished. Meanwhile Ray listens on loopback only and
runs no dashboard process (whose usage-stats module asks the cloud metadata servers who hosts
it, usage stats off or not)."""

import contextlib
import ipaddress
import json
import os
import signal
import socket
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import pytest

from seditor_ros.cli.sweep import sweep_main
from seditor_ros.runs import METRICS_FILE
from seditor_ros.training import sweep
from seditor_ros.training.sweep import SweepSpec, Trial, saved_counters

SWEEP = str(Path(sys.executable).parent / "seditor-sweep")
ENV_STEPS = 800
TINY = ["--set", "num_envs=4", "--set", "initial_random_steps=200", "--set", "batch_size=8",
        "--set", "updates_per_iteration=1", "--set", "log_interval=100",
        "--set", "checkpoint_interval=200", "--set", "eval_interval=1000000000",
        "--set", "eval_episodes=1", "--set", "replay_capacity=20000"]
GRID = ["--tasks", "PointGoal1", "--algos", "seditor", "--seeds", "0", "1",
        "--env-steps", str(ENV_STEPS), "--num-cpus", "1", *TINY]
RAY_AGENTS = ("ray::DashboardAgent", "ray::RuntimeEnvAgent")
"""Ray's per-node agents: after a kill -9 of the driver they try for a minute to tell the
dead GCS that the raylet died, then exit; the test ends them by pid instead of waiting."""
DASHBOARD = "ray/dashboard/dashboard.py"
"""In the command line of Ray's dashboard process."""


def process_table() -> dict[int, tuple[int, str]]:
    """pid -> (parent pid, start time) of every process."""
    table = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            fields = (entry / "stat").read_text().rpartition(")")[2].split()
        except OSError:  # it ended meanwhile
            continue
        table[int(entry.name)] = (int(fields[1]), fields[19])
    return table


def below(root: int, table: dict[int, tuple[int, str]]) -> set[int]:
    """Every pid under `root` in a process_table()."""
    found, frontier = set(), {root}
    while frontier:
        frontier = {pid for pid, (parent, _) in table.items() if parent in frontier}
        found |= frontier
    return found


def listening_addresses(pids: set[int]) -> set[str]:
    """The local addresses of the TCP sockets that the processes `pids` listen on."""
    inodes = set()
    for pid in pids:
        with contextlib.suppress(OSError):  # it ended meanwhile
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                with contextlib.suppress(OSError):
                    inodes.add(os.readlink(fd).removeprefix("socket:[").removesuffix("]"))
    addresses = set()
    for family, table in ((socket.AF_INET, "tcp"), (socket.AF_INET6, "tcp6")):
        for line in Path(f"/proc/net/{table}").read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] == "0A" and fields[9] in inodes:  # TCP_LISTEN
                # Hex, in 32-bit words of host (little-endian) byte order.
                words = bytes.fromhex(fields[1].partition(":")[0])
                raw = b"".join(words[i:i + 4][::-1] for i in range(0, len(words), 4))
                addresses.add(socket.inet_ntop(family, raw))
    return addresses


def is_loopback(address: str) -> bool:
    ip = ipaddress.ip_address(address)
    return (getattr(ip, "ipv4_mapped", None) or ip).is_loopback


def command_line(pid: int) -> str:
    with contextlib.suppress(OSError):  # it ended meanwhile
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    return ""


class Descendants(threading.Thread):
    """Records every process below `root` ((pid, start time): a reused pid is another
    process) until stopped, so that orphans, re-parented to init, are still known. The
    command line is re-read while the process lives: one caught between fork and exec
    shows its parent's command first (under load, often)."""

    def __init__(self, root: int) -> None:
        super().__init__(daemon=True)
        self.root, self.running = root, True
        self.seen: dict[tuple[int, str], str] = {}
        """(pid, start time) -> its command line when last seen alive."""
        self.start()

    def run(self) -> None:
        while self.running:
            table = process_table()
            for pid in below(self.root, table):
                command = command_line(pid)
                if command or (pid, table[pid][1]) not in self.seen:
                    self.seen[pid, table[pid][1]] = command
            time.sleep(0.05)

    def stop(self) -> None:
        self.running = False
        self.join()

    def alive(self) -> dict[int, str]:
        table = process_table()
        alive = {}
        for pid, started in self.seen:
            if pid in table and table[pid][1] == started:
                alive[pid] = command_line(pid)
        return alive

    def wait_gone(self, seconds: float = 20.0, but: tuple[str, ...] = ()) -> None:
        """Every recorded process (except those whose command starts with `but`) ends."""
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            left = {pid: command for pid, command in self.alive().items()
                    if not command.startswith(but)}
            if not left:
                return
            time.sleep(0.1)
        raise AssertionError(f"still running: {left}")


def metrics_steps(run_dir: Path) -> list[int]:
    lines = (run_dir / METRICS_FILE).read_text().splitlines()[1:]
    return [int(line.split(",")[0]) for line in lines]


def attempts(log: Path) -> list[bool]:
    """Whether each attempt in a trial's log resumed: run_trial starts every attempt's
    output with a `# <time> on <host>: <command>` line."""
    return [line.endswith(" --resume") for line in log.read_text().splitlines()
            if line.startswith("# ")]


def test_trials_are_named_from_the_grid_and_bad_configs_fail_before_ray(tmp_path) -> None:
    spec = SweepSpec(tmp_path, ("PointGoal1", "CarGoal1"), ("seditor", "sac-lag"), (0, 1), 10,
                     overrides=("eval_episodes=1",), grid={"batch_size": ("16", "32")})
    trials = spec.trials()
    assert len(trials) == 16 and len({trial.name for trial in trials}) == 16
    assert trials[0] == Trial("PointGoal1", "seditor", 0, (("batch_size", "16"),))
    assert trials[0].name == "PointGoal1_seditor_seed0_batch_size=16"
    assert spec.trial_overrides(trials[0]) == ["eval_episodes=1", "batch_size=16"]
    for bad in (["--grid-set", "no_such_field=1,2"], ["--set", "safety_threshold=0"],
                ["--tasks", "PointGoal9"], ["--set", "batch_size=8", "--grid-set", "batch_size=1"],
                ["--max-concurrent", "0"]):
        with pytest.raises(SystemExit):
            sweep_main(["--sweep-dir", str(tmp_path / "never"), *bad])
    assert not (tmp_path / "never").exists()


@pytest.mark.timeout(600)  # two trials and a resume, on a loaded machine
def test_a_killed_sweep_resumes_skipping_finished_trials(tmp_path, monkeypatch, capsys) -> None:
    monkeypatch.setenv("RAY_USAGE_STATS_ENABLED", "0")
    sweep_dir = tmp_path / "sweep"
    done, killed = (sweep_dir / f"PointGoal1_seditor_seed{seed}" for seed in (0, 1))

    # One trial at a time, so the sweep can be killed between them.
    with (tmp_path / "driver.log").open("w") as log:
        driver = subprocess.Popen([SWEEP, "--sweep-dir", str(sweep_dir), *GRID,
                                   "--max-concurrent", "1"], stdout=log, stderr=log)
    below_driver = Descendants(driver.pid)
    try:
        # Generous: on a loaded 2-core machine (two test workers and more) the first trial
        # alone can take minutes.
        deadline = time.monotonic() + 240
        while time.monotonic() < deadline:
            first, second = saved_counters(done), saved_counters(killed)
            if first and first["env_steps"] >= ENV_STEPS and second:
                break
            assert driver.poll() is None, (tmp_path / "driver.log").read_text()
            time.sleep(0.05)
        else:
            pytest.fail("the second trial saved no counters within 240 s")
        os.kill(driver.pid, signal.SIGKILL)
        driver.wait(timeout=10)
    finally:
        below_driver.stop()
        if driver.poll() is None:
            driver.kill()
    # The trainer dies with its Ray worker, the private Ray instance with its driver.
    assert any("seditor-train" in command for command in below_driver.seen.values())
    below_driver.wait_gone(but=RAY_AGENTS)
    for pid in below_driver.alive():
        os.kill(pid, signal.SIGKILL)
    below_driver.wait_gone()
    at_kill = saved_counters(killed)
    assert 0 < at_kill["env_steps"] < ENV_STEPS
    table = json.loads((sweep_dir / "results.json").read_text())["trials"]
    assert [row["status"] for row in table] == ["finished", "submitted"]  # as it was then
    finished_state = (done / "trainer_state.safetensors").stat().st_mtime_ns

    # What the private Ray instance (this driver included) listens on, once it has started.
    seen: dict[str, Any] = {}
    start_ray = sweep.start_ray

    def start_ray_and_look(address: str | None, num_cpus: int | None) -> Any:
        ray = start_ray(address, num_cpus)
        seen.update(nodes=[node["NodeManagerAddress"] for node in ray.nodes()],
                    gcs=ray.get_runtime_context().gcs_address,
                    listening=listening_addresses({os.getpid(),
                                                   *below(os.getpid(), process_table())}))
        return ray

    monkeypatch.setattr(sweep, "start_ray", start_ray_and_look)
    below_test = Descendants(os.getpid())
    try:
        sweep_main(["--sweep-dir", str(sweep_dir), *GRID])
    finally:
        below_test.stop()
    printed = capsys.readouterr().out
    # Ray's processes and the trainer were seen, and ray.shutdown() left none behind.
    assert any("seditor-train" in command for command in below_test.seen.values())
    below_test.wait_gone(5.0)
    # No dashboard process in either run; this one listened on loopback only.
    commands = [*below_driver.seen.values(), *below_test.seen.values()]
    assert not [command for command in commands if DASHBOARD in command]
    assert seen["nodes"] == ["127.0.0.1"] and seen["gcs"].startswith("127.0.0.1:"), seen
    assert seen["listening"] and all(map(is_loopback, seen["listening"])), seen

    table = json.loads((sweep_dir / "results.json").read_text())["trials"]
    assert [row["trial"] for row in table] == [done.name, killed.name]
    assert [row["status"] for row in table] == ["finished", "finished"]
    assert [row["action"] for row in table] == ["skipped", "resumed"]
    for row in table:
        assert row["env_steps"] >= ENV_STEPS and row["eval_env_steps"] == row["env_steps"]
        assert 0.0 <= row["eval_success_rate"] <= 1.0 and row["eval_violation_rate"] >= 0.0
        assert row["wall_time_s"] > 0 and row["overrides"]["num_envs"] == "4"
    markdown = (sweep_dir / "results.md").read_text()
    assert markdown in printed and markdown.count("| finished |") == 2

    # Skipped: untouched. Resumed from its checkpoint, not from scratch.
    assert (done / "trainer_state.safetensors").stat().st_mtime_ns == finished_state
    assert saved_counters(done)["resumes"] == 0
    resumed = saved_counters(killed)
    assert resumed["resumes"] == 1 and resumed["updates"] > at_kill["updates"]
    steps = metrics_steps(killed)
    assert steps == sorted(set(steps)) and steps[0] == 100 and at_kill["env_steps"] in steps
    assert table[1]["wall_time_s"] > at_kill["wall_time_s"]
    assert attempts(sweep_dir / "logs" / f"{done.name}.log") == [False]
    assert attempts(sweep_dir / "logs" / f"{killed.name}.log") == [False, True]
