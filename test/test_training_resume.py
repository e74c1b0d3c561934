"""kill -9 a real seditor-train run, --resume it: the step counter continues from the last
checkpoint and metrics.csv is appended to (rows after that checkpoint are dropped). A used
run directory is refused without --resume. --init-from forks a run with a changed recipe,
or starts one from a policy checkpoint's networks alone."""

import csv
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import torch

from seditor_ros.policy import ShieldPolicy
from seditor_ros.policy.checkpoint import load_checkpoint
from seditor_ros.training.state import load_state

TRAIN = str(Path(sys.executable).parent / "seditor-train")
TINY = ["--task", "PointGoal1", "--algo", "seditor", "--seed", "1", "--no-progress",
        "--set", "num_envs=4", "--set", "initial_random_steps=200", "--set", "batch_size=8",
        "--set", "log_interval=100", "--set", "checkpoint_interval=400",
        "--set", "eval_interval=1000000000", "--set", "eval_episodes=1",
        "--set", "replay_capacity=20000"]


def metrics_steps(run_dir: Path) -> list[int]:
    with (run_dir / "metrics.csv").open(newline="") as file:
        return [int(row["env_steps"]) for row in csv.DictReader(file)]


def test_resume_after_kill_continues_the_counter_and_appends_metrics(tmp_path) -> None:
    run_dir = tmp_path / "run"
    process = subprocess.Popen([TRAIN, *TINY, "--env-steps", "1000000", "--run-dir", str(run_dir)],
                               stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        # Wait for a checkpoint and for metrics rows written after it, then kill -9.
        while time.monotonic() < deadline:
            state_file = run_dir / "trainer_state.safetensors"
            if state_file.exists() and (run_dir / "metrics.csv").exists() and \
                    max(metrics_steps(run_dir)) > 400 + 200:
                break
            assert process.poll() is None, process.stderr.read().decode()
            time.sleep(0.05)
        os.kill(process.pid, signal.SIGKILL)
        process.wait(timeout=10)
    finally:
        if process.poll() is None:
            process.kill()
    checkpoint = load_state(run_dir / "trainer_state.safetensors")["counters"]
    killed_at = max(metrics_steps(run_dir))
    assert checkpoint["env_steps"] < killed_at  # some rows came after the last checkpoint

    target = killed_at + 600
    refused = subprocess.run([TRAIN, *TINY, "--env-steps", str(target), "--run-dir", str(run_dir)],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode != 0 and "--resume" in refused.stderr  # never silently restarts
    subprocess.run([TRAIN, *TINY, "--env-steps", str(target), "--run-dir", str(run_dir),
                    "--resume"], check=True, capture_output=True, timeout=120)

    state = load_state(run_dir / "trainer_state.safetensors")
    assert state["counters"]["resumes"] == 1
    assert state["counters"]["env_steps"] >= target
    assert state["counters"]["updates"] > checkpoint["updates"]
    steps = metrics_steps(run_dir)
    assert steps == sorted(set(steps))  # appended, no duplicated or rewound rows
    assert steps[0] == 100 and steps[-1] >= target
    resumed_rows = [value for value in steps if value > checkpoint["env_steps"]]
    assert resumed_rows[0] > checkpoint["env_steps"]  # the counter continued
    policy = ShieldPolicy.load(run_dir / "policy.safetensors", require_editor=True)
    assert policy.metadata.steps == state["counters"]["env_steps"]
    assert "--resume" in policy.metadata.command
    assert policy.metadata.evaluation["episodes"] == 1

    # Every periodic evaluation (here: the final one) leaves a loadable policy snapshot.
    final = state["counters"]["env_steps"]
    snapshot = ShieldPolicy.load(run_dir / "snapshots" / f"policy-{final:09d}.safetensors")
    assert snapshot.metadata.evaluation["env_steps"] == final


def test_init_from_forks_a_run_with_a_changed_recipe_and_leaves_the_source_alone(tmp_path) -> None:
    source = tmp_path / "source"
    subprocess.run([TRAIN, *TINY, "--env-steps", "800", "--run-dir", str(source)],
                   check=True, capture_output=True, timeout=120)
    source_state = (source / "trainer_state.safetensors").read_bytes()
    before = load_state(source / "trainer_state.safetensors")

    refused = subprocess.run([TRAIN, "--init-from", str(source), "--run-dir", str(tmp_path / "x"),
                              "--set", "edit_gate=false", "--env-steps", "1600", "--no-progress"],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode != 0 and "edit_gate" in refused.stderr  # weights would not fit

    fork = tmp_path / "fork"
    subprocess.run([TRAIN, "--init-from", str(source), "--run-dir", str(fork),
                    "--set", "violation_target=0.01", "--set", "learning_rate=0.0001",
                    "--env-steps", "1600", "--no-progress"],
                   check=True, capture_output=True, timeout=120)
    assert (source / "trainer_state.safetensors").read_bytes() == source_state
    state = load_state(fork / "trainer_state.safetensors")
    changed = {"violation_target": 0.01, "learning_rate": 0.0001}
    assert state["config"] == {**before["config"], **changed}
    optimizers = {name: part for name, part in state["algorithm"].items()
                  if name.endswith("optimizer")}
    assert before["algorithm"]["um_optimizer"]["param_groups"][0]["lr"] == 3e-4
    for name, optimizer in optimizers.items():  # the saved rates must not override the new one
        before_rate = before["algorithm"][name]["param_groups"][0]["lr"]
        expected = 0.0001 if before_rate == 3e-4 else before_rate  # λ keeps its own rate
        assert optimizer["param_groups"][0]["lr"] == expected, name
    assert (state["task"], state["seed"]) == (before["task"], before["seed"])
    assert state["counters"]["env_steps"] >= 1600
    assert state["counters"]["updates"] > before["counters"]["updates"]  # it went on training
    assert min(metrics_steps(fork)) > before["counters"]["env_steps"]  # counting on from 800
    policy = ShieldPolicy.load(fork / "policy.safetensors", require_editor=True)
    assert "--init-from" in policy.metadata.command
    assert policy.metadata.training_config["violation_target"] == 0.01
    assert policy.metadata.forked_from == {  # the lineage, since the config alone misleads
        "run_dir": str(source), "env_steps": before["counters"]["env_steps"],
        "changed": changed, "source_forked_from": None}
    assert "forked_from" not in ShieldPolicy.load(source / "policy.safetensors").metadata.to_dict()


def test_init_from_a_policy_checkpoint_warms_up_fresh_critics_before_the_actors_move(
    tmp_path,
) -> None:
    # A shipped model is only a policy checkpoint: its run directory (critics, optimisers,
    # λ) is gone. Stand in for one with a tiny run's policy file, the run directory deleted.
    source = tmp_path / "source"
    subprocess.run([TRAIN, *TINY, "--env-steps", "800", "--run-dir", str(source)],
                   check=True, capture_output=True, timeout=120)
    shipped = tmp_path / "Shipped.safetensors"
    shipped.write_bytes((source / "policy.safetensors").read_bytes())
    source_tensors, source_metadata = load_checkpoint(shipped)
    for path in sorted(source.rglob("*"), reverse=True):
        path.unlink() if path.is_file() else path.rmdir()

    def start(run_dir: Path, *settings: str) -> subprocess.CompletedProcess:
        return subprocess.run([TRAIN, "--init-from", str(shipped), "--run-dir", str(run_dir),
                               "--env-steps", "1600", "--no-progress",
                               *[part for setting in settings for part in ("--set", setting)]],
                              capture_output=True, text=True, timeout=120)

    refused = start(tmp_path / "x", "edit_gate=false")
    assert refused.returncode != 0 and "edit_gate" in refused.stderr  # weights would not fit
    truncated = tmp_path / "Truncated.safetensors"
    truncated.write_bytes(shipped.read_bytes()[:-100])
    refused = subprocess.run([TRAIN, "--init-from", str(truncated), "--run-dir",
                              str(tmp_path / "y"), "--env-steps", "1600", "--no-progress"],
                             capture_output=True, text=True, timeout=120)
    assert refused.returncode != 0 and "truncated or corrupt" in refused.stderr

    # Warm-up longer than the run: critics learn, the shipped networks stay bit for bit.
    warming = tmp_path / "warming"
    start(warming, "critic_warmup_steps=1000000", "initial_lambda=5.0").check_returncode()
    state = load_state(warming / "trainer_state.safetensors")
    assert state["counters"]["updates"] > 0
    assert state["counters"]["critics_only_until"] == 800 + 1_000_000
    assert min(metrics_steps(warming)) > 800  # counting on from the checkpoint's steps
    warmed_tensors, metadata = load_checkpoint(warming / "policy.safetensors")
    assert set(warmed_tensors) == set(source_tensors)
    for name, tensor in source_tensors.items():
        assert torch.equal(warmed_tensors[name], tensor), name
    assert metadata.training_config == {
        **source_metadata.training_config,
        "critic_warmup_steps": 1_000_000, "initial_lambda": 5.0}
    assert metadata.forked_from == {
        "checkpoint": str(shipped), "env_steps": 800,
        "changed": {"critic_warmup_steps": 1_000_000, "initial_lambda": 5.0},
        "source_forked_from": None}

    # A warm-up that ends within the run: after it the actors follow the critics.
    tuned = tmp_path / "tuned"
    start(tuned, "critic_warmup_steps=400").check_returncode()
    tuned_tensors, _ = load_checkpoint(tuned / "policy.safetensors")
    changed = [name for name, tensor in source_tensors.items()
               if not torch.equal(tuned_tensors[name], tensor)]
    assert {name.split(".")[0] for name in changed} == {"um", "se", "gate"}
    ShieldPolicy.load(tuned / "policy.safetensors", require_editor=True)
