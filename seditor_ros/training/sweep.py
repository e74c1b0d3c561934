"""`seditor-sweep`: a grid of seditor-train runs (tasks x algorithms x seeds x --grid-set
values) scheduled by Ray, resumable, gathered into one table.

Sweep directory:
    <trial>/            the trial's seditor-train run directory (trainer.py lists its files),
                        named <task>_<algorithm>_seed<seed>[_<field>=<value>...] (the
                        --grid-set values; the common --set overrides are in the table)
    logs/<trial>.log    the trial's seditor-train output, every attempt appended
    results.json        per trial: task, algorithm, seed, overrides, env steps, the final
                        periodic evaluation from metrics.csv, wall time, status
    results.md          the same as a markdown table
    .lock               held by the running sweep (two sweeps would train one run twice)
Both results files are rewritten whenever a trial ends, so a killed sweep leaves a table.
Status of a trial: finished (its counter reached --env-steps), failed (this sweep's attempt
exited non-zero or raised), submitted (handed to Ray: running or waiting for a CPU), queued
(waiting for --max-concurrent), incomplete (a checkpoint below --env-steps), pending (none).

Resume: the run directories are the sweep's whole state. A trial whose saved env-step
counter (trainer_state.safetensors) has reached --env-steps is finished and skipped; any
other runs `seditor-train --resume`, which continues from its last checkpoint (with its
saved config: --preset and --set reach new trials only) or starts afresh if there is none.
So a killed sweep, or one to be taken further, is resumed by running it again (with a
larger --env-steps).

Why a `nice`d `seditor-train` subprocess per trial, not the Trainer inside the Ray task:
torch's thread count and RNG are process-wide, so trials sharing a Ray worker would
disturb each other; a trial that crashes or leaks memory takes down only itself; each trial
is exactly the command in its log (rerunnable by hand); and resuming is the trainer's own,
tested path. The Ray task (1 CPU) only launches and waits, and the trainer dies with the
task's worker (PR_SET_PDEATHSIG), which dies with the local Ray instance, which dies with
this driver: a killed sweep leaves no training behind (after a kill -9, Ray's two node
agents linger for a minute, trying to report to the dead GCS, then exit).

Local by default: a private Ray instance on this machine, started only if a trial is left
to run (no dashboard process, no usage stats: nothing contacts the network; Ray's
processes listen on loopback ports only, behind its token authentication). With --address,
the same sweep runs on an existing Ray cluster; every node then needs this package
installed and the sweep directory on a filesystem that the nodes and this driver share.

Ray workers import this module to run `run_trial`: its top level imports no torch (the
driver's helpers import the trainer's file names lazily, already loaded by the CLI).
"""

from __future__ import annotations

import contextlib
import csv
import ctypes
import datetime
import fcntl
import itertools
import json
import math
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import partial
from pathlib import Path
from typing import Any

from safetensors import safe_open

RESULTS_JSON = "results.json"
RESULTS_MARKDOWN = "results.md"
LOG_DIR = "logs"
LOCK_FILE = ".lock"
TRIAL_RETRIES = 2
"""Ray reruns a trial whose worker or node died this often; the rerun resumes it."""
OBJECT_STORE_BYTES = 100 * 1024 * 1024
"""Local Ray's shared-memory object store: trials return small dicts, so Ray's minimum-ish
size rather than its default of 30 % of RAM."""
PR_SET_PDEATHSIG = 1
"""linux/prctl.h: the signal a process gets when its parent dies."""

_LIBC = ctypes.CDLL(None, use_errno=True) if sys.platform == "linux" else None
"""Loaded before any fork: the child must not load libraries between fork and exec."""


@dataclass(frozen=True)
class Trial:
    """One training run of the grid."""

    task: str
    algorithm: str
    seed: int
    grid: tuple[tuple[str, str], ...] = ()
    """This trial's --grid-set values as (field, value) pairs."""

    @property
    def name(self) -> str:
        parts = [self.task, self.algorithm, f"seed{self.seed}"]
        parts += [f"{name}={value}" for name, value in self.grid]
        return re.sub(r"[^A-Za-z0-9._=+-]", "-", "_".join(parts))  # one path component


@dataclass(frozen=True)
class SweepSpec:
    """What seditor-sweep was asked to run (recorded in results.json)."""

    sweep_dir: Path
    tasks: tuple[str, ...]
    algorithms: tuple[str, ...]
    seeds: tuple[int, ...]
    env_steps: int
    preset: str = "dropin"
    overrides: tuple[str, ...] = ()
    """FIELD=VALUE pairs (seditor-train --set) common to every trial."""
    grid: dict[str, tuple[str, ...]] = field(default_factory=dict)
    """field -> values: every combination of them is a trial (with each task, algo, seed)."""

    def trials(self) -> list[Trial]:
        grids = list(itertools.product(*(
            [(name, value) for value in values] for name, values in self.grid.items()
        )))
        trials = [Trial(task, algorithm, seed, grid) for task, algorithm, grid, seed
                  in itertools.product(self.tasks, self.algorithms, grids, self.seeds)]
        names = [trial.name for trial in trials]
        if len(set(names)) != len(names):
            raise ValueError(f"two trials share a run directory name: {names}")
        return trials

    def trial_overrides(self, trial: Trial) -> list[str]:
        return [*self.overrides, *(f"{name}={value}" for name, value in trial.grid)]

    def train_arguments(self, trial: Trial) -> list[str]:
        """seditor-train's arguments for a trial (run_trial adds --resume where it resumes)."""
        arguments = ["--task", trial.task, "--algo", trial.algorithm, "--seed", str(trial.seed),
                     "--env-steps", str(self.env_steps), "--run-dir",
                     str(self.sweep_dir / trial.name), "--preset", self.preset, "--no-progress"]
        for pair in self.trial_overrides(trial):
            arguments += ["--set", pair]
        return arguments

    def to_dict(self) -> dict[str, Any]:
        return {"sweep_dir": str(self.sweep_dir), "tasks": list(self.tasks),
                "algorithms": list(self.algorithms), "seeds": list(self.seeds),
                "env_steps": self.env_steps, "preset": self.preset,
                "overrides": list(self.overrides),
                "grid": {name: list(values) for name, values in self.grid.items()}}


# ---------------------------------------------------------------------- inside a Ray task


def trainer_executable() -> str:
    """seditor-train beside this Python (a venv's bin/), else the one on PATH."""
    beside = Path(sys.executable).with_name("seditor-train")
    found = str(beside) if beside.is_file() else shutil.which("seditor-train")
    if found is None:
        raise FileNotFoundError(f"no seditor-train beside {sys.executable} or on PATH")
    return found


def _prepare_child(niceness: int, parent: int) -> None:
    """Between fork and exec: the trainer's niceness; it dies with its Ray worker."""
    # Absolute: Ray runs its workers at niceness 15 or more. Going below that takes
    # CAP_SYS_NICE; without it the trainer keeps the worker's (higher) niceness.
    with contextlib.suppress(PermissionError):
        os.setpriority(os.PRIO_PROCESS, 0, niceness)
    if _LIBC is not None:
        _LIBC.prctl(PR_SET_PDEATHSIG, int(signal.SIGKILL))
        if os.getppid() != parent:  # the worker died before prctl took effect
            os._exit(1)


def run_trial(arguments: list[str], run_dir: str, state_file: str, log_file: str,
              niceness: int) -> dict[str, Any]:
    """One attempt at a trial (the body of its Ray task): `seditor-train ARGUMENTS`, with
    --resume if run_dir holds a checkpoint, its output appended to log_file. Decided here,
    not by the driver, so that Ray's rerun of a lost task resumes too. Returns what the
    run directory cannot tell."""
    run = Path(run_dir)
    resumed = (run / state_file).is_file()
    if run.exists() and not resumed:
        # Killed before its first checkpoint: nothing to resume, and a fresh run would
        # append to the old metrics.csv and TensorBoard events.
        shutil.rmtree(run)
    log = Path(log_file)
    log.parent.mkdir(parents=True, exist_ok=True)
    command = [trainer_executable(), *arguments, *(["--resume"] if resumed else [])]
    started = time.monotonic()
    with log.open("a") as output:
        output.write(f"# {datetime.datetime.now().isoformat(timespec='seconds')} on "
                     f"{socket.gethostname()}: {shlex.join(command)}\n")
        output.flush()
        returncode = subprocess.run(
            command, stdin=subprocess.DEVNULL, stdout=output, stderr=subprocess.STDOUT,
            preexec_fn=partial(_prepare_child, niceness, os.getpid()), check=False,
        ).returncode
    return {"action": "resumed" if resumed else "started", "returncode": returncode,
            "attempt_s": round(time.monotonic() - started, 1), "node": socket.gethostname()}


# ---------------------------------------------------------------------- reading run dirs


class _NoTensors(dict):
    """For unflatten() of a header-only read: every tensor (weights, RNG) reads as None."""

    def __missing__(self, key: str) -> None:
        return None


def saved_counters(run_dir: Path) -> dict[str, Any] | None:
    """The trainer's counters at its last checkpoint (None: no checkpoint yet), from the
    safetensors header alone: a sweep's table must not load every trial's weights."""
    from seditor_ros.policy.checkpoint import METADATA_KEY
    from seditor_ros.runs import STATE_FILE
    from seditor_ros.training.state import unflatten

    path = run_dir / STATE_FILE
    if not path.is_file():
        return None
    with safe_open(str(path), framework="np") as file:
        skeleton = json.loads(file.metadata()[METADATA_KEY])["tree"]
    return unflatten(skeleton, _NoTensors())["counters"]


def _number(text: str | None) -> float | None:
    """A metrics.csv cell as a JSON-safe number (None: empty or NaN)."""
    if not text:
        return None
    value = float(text)
    return value if math.isfinite(value) else None


def final_evaluation(run_dir: Path) -> dict[str, float | int | None]:
    """The last periodic evaluation in metrics.csv (the trainer always ends on one)."""
    from seditor_ros.runs import METRICS_FILE

    found: dict[str, float | int | None] = dict.fromkeys(
        ("eval_env_steps", "eval_success_rate", "eval_violation_rate"))
    path = run_dir / METRICS_FILE
    if path.is_file():
        with path.open(newline="") as file:
            for row in csv.DictReader(file):
                if row["eval_success_rate"]:
                    found = {"eval_env_steps": int(row["env_steps"]),
                             "eval_success_rate": _number(row["eval_success_rate"]),
                             "eval_violation_rate": _number(row["eval_violation_rate"])}
    return found


def is_finished(spec: SweepSpec, trial: Trial) -> bool:
    counters = saved_counters(spec.sweep_dir / trial.name)
    return counters is not None and counters["env_steps"] >= spec.env_steps


def trial_row(spec: SweepSpec, trial: Trial, attempt: dict[str, Any] | None) -> dict[str, Any]:
    """One row of the table: the run directory's progress plus this sweep's last attempt
    (None: not launched by this invocation)."""
    run_dir = spec.sweep_dir / trial.name
    counters = saved_counters(run_dir)
    attempt = attempt or {}
    if counters is not None and counters["env_steps"] >= spec.env_steps:
        status = "finished"
    elif attempt.get("action") == "queued":
        status = "submitted" if attempt.get("submitted") else "queued"
    elif attempt.get("error") or attempt.get("returncode", 0) != 0:
        status = "failed"
    else:
        status = "incomplete" if counters is not None else "pending"
    return {
        "trial": trial.name, "task": trial.task, "algorithm": trial.algorithm,
        "seed": trial.seed, "grid": dict(trial.grid),
        "overrides": dict(pair.split("=", 1) for pair in spec.trial_overrides(trial)),
        "env_steps": counters["env_steps"] if counters else 0,
        "target_env_steps": spec.env_steps,
        **final_evaluation(run_dir),
        "wall_time_s": round(counters["wall_time_s"], 1) if counters else None,
        "resumes": counters["resumes"] if counters else 0,
        "status": status,
        "action": attempt.get("action", "-"),
        "returncode": attempt.get("returncode"),
        "attempt_s": attempt.get("attempt_s"),
        "error": attempt.get("error"),
        "run_dir": str(run_dir),
        "log": str(spec.sweep_dir / LOG_DIR / f"{trial.name}.log"),
    }


# ---------------------------------------------------------------------- the table


def _cell(value: float | None, spec: str) -> str:
    return "-" if value is None else format(value, spec)


def markdown_table(spec: SweepSpec, rows: list[dict[str, Any]]) -> str:
    counts = {status: sum(row["status"] == status for row in rows)
              for status in dict.fromkeys(row["status"] for row in rows)}
    lines = [
        f"# seditor-sweep {spec.sweep_dir}",
        "",
        f"{len(rows)} trials to {spec.env_steps} env steps, preset {spec.preset}, common "
        f"overrides: {', '.join(spec.overrides) or 'none'}. Status: "
        + ", ".join(f"{count} {status}" for status, count in counts.items())
        + ". Eval: the last periodic evaluation in metrics.csv; wall time: the trainer's "
        "(all attempts); this run: what this invocation did.",
        "",
        "| trial | task | algorithm | seed | overrides | env steps | eval success | "
        "eval violations / step | wall time (s) | status | this run |",
        "|---|---|---|---:|---|---:|---:|---:|---:|---|---|",
    ]
    for row in rows:
        grid = ", ".join(f"{name}={value}" for name, value in row["grid"].items()) or "-"
        lines.append(
            f"| {row['trial']} | {row['task']} | {row['algorithm']} | {row['seed']} | {grid} "
            f"| {row['env_steps']} | {_cell(row['eval_success_rate'], '.2f')} "
            f"| {_cell(row['eval_violation_rate'], '.2e')} | {_cell(row['wall_time_s'], '.0f')} "
            f"| {row['status']} | {row['action']} |"
        )
    return "\n".join(lines) + "\n"


def write_results(spec: SweepSpec, rows: list[dict[str, Any]]) -> None:
    """results.json and results.md, each replaced atomically (readable mid-sweep)."""
    from seditor_ros.policy.checkpoint import write_atomically

    document = {"sweep": spec.to_dict(),
                "updated": datetime.datetime.now().isoformat(timespec="seconds"),
                "trials": rows}
    write_atomically(spec.sweep_dir / RESULTS_JSON, json.dumps(document, indent=2).encode())
    write_atomically(spec.sweep_dir / RESULTS_MARKDOWN, markdown_table(spec, rows).encode())


# ---------------------------------------------------------------------- the driver


@contextmanager
def _locked(sweep_dir: Path) -> Iterator[None]:
    """One sweep per directory at a time; the OS drops the lock if this process dies."""
    with (sweep_dir / LOCK_FILE).open("w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            raise SystemExit(f"another seditor-sweep is running in {sweep_dir}") from None
        yield


def start_ray(address: str | None, num_cpus: int | None) -> Any:
    """Connect to the cluster at `address`, or start a private local Ray instance."""
    import logging
    from unittest import mock

    # Read by Ray when it starts; set before the import so no code path sees it unset.
    os.environ["RAY_USAGE_STATS_ENABLED"] = "0"
    import ray
    from ray._private import ray_constants, services

    if address is not None:
        ray.init(address=address, logging_level=logging.WARNING, log_to_driver=False)
        return ray
    # The private instance sends nothing off this machine (internals of ray==2.60.0):
    # - Ray's single-node mode (its default on macOS and Windows) makes 127.0.0.1 the node's
    #   address, so GCS, raylet, object store and workers listen on loopback only, not on
    #   every interface; _node_ip_address="127.0.0.1" is turned back into the interface's
    #   address (services.resolve_ip_for_localhost).
    # - No dashboard process: with include_dashboard=False it runs UsageStatsHead alone,
    #   which asks 169.254.169.254 and metadata.google.internal which cloud it runs on
    #   before it reads RAY_USAGE_STATS_ENABLED (usage_lib.get_cluster_config_to_report).
    #   (None, None) is what start_api_server returns, and Ray carries on with, when that
    #   process fails to start and the dashboard was not asked for.
    with mock.patch.object(ray_constants, "ENABLE_RAY_CLUSTER", False), \
            mock.patch.object(services, "start_api_server", return_value=(None, None)):
        # "local" never joins a cluster named by RAY_ADDRESS or found running here.
        ray.init(address="local", num_cpus=num_cpus or len(os.sched_getaffinity(0)),
                 include_dashboard=False, object_store_memory=OBJECT_STORE_BYTES,
                 logging_level=logging.WARNING, log_to_driver=False)
    return ray


def run_sweep(spec: SweepSpec, address: str | None = None, num_cpus: int | None = None,
              max_concurrent: int | None = None, niceness: int = 10) -> list[dict[str, Any]]:
    """Run every unfinished trial of `spec` (see the module docstring); returns the rows of
    the table, which is also written to the sweep directory."""
    from seditor_ros.runs import STATE_FILE

    spec.sweep_dir.mkdir(parents=True, exist_ok=True)
    trials = spec.trials()
    attempts: dict[str, dict[str, Any]] = {}

    def write() -> list[dict[str, Any]]:
        rows = [trial_row(spec, trial, attempts.get(trial.name)) for trial in trials]
        write_results(spec, rows)
        return rows

    with _locked(spec.sweep_dir):
        todo = []
        for trial in trials:
            if is_finished(spec, trial):
                attempts[trial.name] = {"action": "skipped"}
            else:
                attempts[trial.name] = {"action": "queued"}
                todo.append(trial)
        rows = write()
        if not todo:
            return rows  # no Ray needed
        ray = start_ray(address, num_cpus)
        try:
            task = ray.remote(num_cpus=1, max_retries=TRIAL_RETRIES)(run_trial)
            in_flight: dict[Any, Trial] = {}
            while todo or in_flight:
                # The driver caps concurrency; within the cap Ray's CPU count decides.
                while todo and (max_concurrent is None or len(in_flight) < max_concurrent):
                    trial = todo.pop(0)
                    run_dir = spec.sweep_dir / trial.name
                    log = spec.sweep_dir / LOG_DIR / f"{trial.name}.log"
                    reference = task.remote(spec.train_arguments(trial), str(run_dir),
                                            STATE_FILE, str(log), niceness)
                    in_flight[reference] = trial
                    attempts[trial.name]["submitted"] = True
                write()
                done, _ = ray.wait(list(in_flight), num_returns=1)
                trial = in_flight.pop(done[0])
                try:
                    attempts[trial.name] = ray.get(done[0])
                except Exception as error:  # run_trial raised, or TRIAL_RETRIES + 1 workers died
                    attempts[trial.name] = {"action": "error", "error": repr(error)}
        finally:
            ray.shutdown()  # a local instance stops; trainers still running die with it
            for attempt in attempts.values():
                if attempt["action"] == "queued":
                    attempt.update(action="interrupted", submitted=False)
            rows = write()
    return rows
