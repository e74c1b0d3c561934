"""Learning curves from run directories: success rate and violation rate (log scale, with
the c = 5e-4 target line) against env steps, one curve per run (like the paper's fig. 8)."""

from __future__ import annotations

import csv
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt

from seditor_ros.training.evaluation import VIOLATION_TARGET
from seditor_ros.training.trainer import METRICS_FILE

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


def plot_runs(run_dirs: list[Path], out: Path) -> None:
    figure, (success_axis, violation_axis) = plt.subplots(1, 2, figsize=(11, 4))
    for run_dir in run_dirs:
        steps, success, violation, source = read_curve(run_dir)
        label = f"{run_dir.name} ({source})"
        success_axis.plot(steps, success, label=label)
        violation_axis.plot(steps, violation, label=label)
    violation_axis.axhline(VIOLATION_TARGET, color="red", linestyle="--", label="c = 5e-4")
    violation_axis.set_yscale("log")
    success_axis.set(xlabel="env steps", ylabel="success rate ↑", ylim=(-0.02, 1.02))
    violation_axis.set(xlabel="env steps", ylabel="violation rate ↓ (log)")
    for axis in (success_axis, violation_axis):
        axis.grid(alpha=0.3)
        axis.legend(fontsize=8)
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out, dpi=120)
    plt.close(figure)
