"""Learning curves from run directories: success rate and violation rate (log scale, with
each run's target c) against env steps, one curve per run (like the paper's fig. 8)."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from seditor_ros import contract
from seditor_ros.assessment.actors import shield_actor
from seditor_ros.policy.checkpoint import (
    PAPER_VIOLATION_TARGET,
    CheckpointError,
    CheckpointMetadata,
    load_checkpoint,
)
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.policy.networks import algorithm_spec
from seditor_ros.runs import METRICS_FILE, POLICY_FILE
from sim_bridge.world import SafetyGymEnv
from sim_bridge.world.tasks import KINDS

VIOLATION_FLOOR = 1e-5
"""Zero violation rates are drawn here (a log axis cannot show 0)."""


def read_curve(run_dir: Path) -> tuple[list[int], list[float], list[float], str]:
    """(steps, success, violation, source): evaluation rows if any, else training rows."""
    with (run_dir / METRICS_FILE).open(newline="") as file:
        rows = list(csv.DictReader(file))
    source = "eval" if any(row["eval_success_rate"] for row in rows) else "train"
    rows = [row for row in rows if row[f"{source}_success_rate"] not in ("", "nan")]
    steps = [int(row["env_steps"]) for row in rows]
    success = [float(row[f"{source}_success_rate"]) for row in rows]
    violation = [max(float(row[f"{source}_violation_rate"]), VIOLATION_FLOOR) for row in rows]
    return steps, success, violation, source


def run_metadata(run_dir: Path) -> CheckpointMetadata | None:
    """The metadata of a run's policy checkpoint (None while the run has none yet)."""
    try:
        return load_checkpoint(run_dir / POLICY_FILE)[1]
    except CheckpointError:
        return None


def violation_target_line(metadata: CheckpointMetadata | None) -> float | None:
    """c to draw for a run whose checkpoint has `metadata` (the paper's if the run has no
    checkpoint yet); None for an unconstrained algorithm (SAC), which has no target."""
    if metadata is None:
        return PAPER_VIOLATION_TARGET
    if not algorithm_spec(metadata.algorithm).constrained:
        return None
    return metadata.violation_target


def runs_by_task(metadata: dict[Path, CheckpointMetadata | None]) -> dict[str, list[Path]]:
    """Run directories grouped by the task their checkpoint records (tasks in first-seen
    order), from each run directory's checkpoint metadata (run_metadata)."""
    groups: dict[str, list[Path]] = {}
    for run_dir, run in metadata.items():
        if run is None:
            raise ValueError(f"{run_dir} has no {POLICY_FILE} yet: its task is unknown")
        groups.setdefault(run.task, []).append(run_dir)
    return groups


def plot_runs(run_dirs: list[Path], out: Path, by_task: bool = False) -> None:
    """One row of (success, violation) axes for all runs, or with `by_task` one row per task
    (e.g. SEditor beside SAC-Lag and SAC on each task of the paper's table)."""
    recorded = {run_dir: run_metadata(run_dir) for run_dir in run_dirs}
    groups = runs_by_task(recorded) if by_task else {"": run_dirs}
    figure, axes = plt.subplots(len(groups), 2, figsize=(11, 4 * len(groups)), squeeze=False)
    for (task, runs), (success_axis, violation_axis) in zip(groups.items(), axes, strict=True):
        for run_dir in runs:
            steps, success, violation, source = read_curve(run_dir)
            label = f"{run_dir.name} ({source})"
            success_axis.plot(steps, success, label=label)
            violation_axis.plot(steps, violation, label=label)
        for target in sorted({violation_target_line(recorded[run_dir]) for run_dir in runs}
                             - {None}):
            violation_axis.axhline(target, color="red", linestyle="--", label=f"c = {target:g}")
        violation_axis.set_yscale("log")
        success_axis.set(xlabel="env steps", ylabel="success rate ↑", ylim=(-0.02, 1.02),
                         title=task)
        violation_axis.set(xlabel="env steps", ylabel="violation rate ↓ (log)", title=task)
        for axis in (success_axis, violation_axis):
            axis.grid(alpha=0.3)
            axis.legend(fontsize=8)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    # A lower resolution keeps a figure of many task rows at a few hundred kB.
    figure.savefig(out, dpi=120 if len(groups) == 1 else 80)
    plt.close(figure)


INTERVENTION_EPISODES = 30
"""Episodes (fresh robot starts on one layout) behind an intervention map."""
START_CLEARANCE = 0.5
"""m: a fresh start keeps this far from every object's centre."""


def intervention_positions(
    policy: ShieldPolicy, task: str, proposals: str, seed: int,
    episodes: int = INTERVENTION_EPISODES,
) -> tuple[np.ndarray, np.ndarray, SafetyGymEnv]:
    """Robot positions (M, 2) and edits max |a - â| (M,) of `episodes` episodes on one
    layout (the first of `seed`), each from a fresh random start; and the env."""
    env = SafetyGymEnv(task)
    env.reset(seed=seed)
    objects = {kind: array[~np.isnan(array).any(1)].tolist()
               for kind, array in env.start_layout.positions.items()}
    centres = np.concatenate([np.asarray(points).reshape(-1, 2) for points in objects.values()])
    rng = np.random.default_rng(seed)
    actor = shield_actor(policy, proposals, "learned", seed)
    half = env.task_spec.extent - START_CLEARANCE
    positions, edits = [], []
    for _ in range(episodes):
        while True:
            start = rng.uniform(-half, half, 2)
            if np.hypot(*(centres - start).T).min() > START_CLEARANCE:
                break
        layout = {"robot": (*start, rng.uniform(-np.pi, np.pi)), **objects}
        stack = contract.FrameStack()
        observation = stack.reset(env.reset(options={"layout": layout})[0])
        episode_start = np.ones(1, dtype=bool)
        while True:
            executed, proposed = actor(observation[None], episode_start)
            positions.append(env.robot_pose()[:2])
            edits.append(float(np.abs(executed - proposed).max()))
            frame, _, terminated, truncated, _ = env.step(executed[0])
            if terminated or truncated:
                break
            observation, episode_start = stack.push(frame), np.zeros(1, dtype=bool)
    return np.array(positions), np.array(edits), env


def plot_interventions(
    policy: ShieldPolicy, task: str, proposals: str, seed: int, out: Path,
    episodes: int = INTERVENTION_EPISODES,
) -> None:
    """Where on one layout the editor edits: mean |a - â| per cell, objects drawn."""
    positions, edits, env = intervention_positions(policy, task, proposals, seed, episodes)
    figure, axis = plt.subplots(figsize=(6, 5.2))
    extent = env.task_spec.extent
    cells = axis.hexbin(positions[:, 0], positions[:, 1], C=edits, reduce_C_function=np.mean,
                        gridsize=28, extent=(-extent, extent, -extent, extent), cmap="viridis",
                        vmin=0.0, vmax=1.0, mincnt=1)
    figure.colorbar(cells, label="mean edit max |a − â| (0.1: counted as edited)")
    for world_object in env.objects():
        colour = np.array(KINDS[world_object.group].rgb) / 255
        radius = world_object.size[0]
        axis.add_patch(plt.Circle((world_object.x, world_object.y), radius, fill=False,
                                  color=colour, linewidth=2))
    axis.set(xlim=(-extent, extent), ylim=(-extent, extent), aspect="equal",
             title=f"{task}: {proposals} → editor\n{len(positions):,} steps from {episodes} "
                   f"starts on one layout (seed {seed})")
    axis.title.set_fontsize(10)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=110)
    plt.close(figure)
