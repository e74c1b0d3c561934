"""seditor-eval and seditor-plot on real checkpoints and a metrics.csv in the trainer's format."""

import csv
import json

from PIL import Image

from seditor_ros.policy.inference import save_initial_checkpoint
from seditor_ros.training.cli import eval_main, plot_main
from seditor_ros.training.trainer import METRICS_COLUMNS, METRICS_FILE


def test_eval_reports_metrics_with_intervals_swu_and_a_gif(tmp_path, capsys) -> None:
    checkpoint = tmp_path / "initial.safetensors"
    save_initial_checkpoint(checkpoint, "PointGoal1", seed=0)
    video = tmp_path / "episode.gif"
    eval_main(["--checkpoint", str(checkpoint), "--episodes", "2", "--seed", "4", "--json",
               "--reference-success", "0.5", "--video", str(video)])
    summary = json.loads(capsys.readouterr().out)
    # A fresh policy's mode is zero velocity: it never reaches a goal in 1000 steps.
    assert summary["episodes"] == 2 and summary["steps"] == 2000
    assert summary["success_rate"] == 0.0 and summary["swu"] == 0.0
    for key in ("success_rate", "violation_rate", "return"):
        low, high = summary[f"{key}_ci95"]
        assert low <= summary[key] <= high
    assert summary["algorithm"] == "seditor" and summary["steps_trained"] == 0
    with Image.open(video) as gif:
        # The robot stands still, so pillow merges the identical frames; their durations
        # add up to the first episode's 1000 steps at 50 Hz.
        total_ms = 0
        for index in range(gif.n_frames):
            gif.seek(index)
            total_ms += gif.info["duration"]
        assert abs(total_ms - 20_000) <= 40


def test_plot_draws_every_run(tmp_path) -> None:
    runs = []
    for name, violation in (("seditor", 1e-3), ("sac-lag", 0.0)):
        run_dir = tmp_path / name
        run_dir.mkdir()
        with (run_dir / METRICS_FILE).open("w", newline="") as file:
            writer = csv.DictWriter(file, METRICS_COLUMNS)
            writer.writeheader()
            for step in (5000, 10000):
                writer.writerow({"env_steps": step, "train_success_rate": 0.1,
                                 "train_violation_rate": violation,
                                 "eval_success_rate": 0.2 if step == 10000 else "",
                                 "eval_violation_rate": violation if step == 10000 else ""})
        runs.append(str(run_dir))
    out = tmp_path / "curves.png"
    plot_main([*runs, "--out", str(out)])
    with Image.open(out) as image:
        assert image.size[0] > 600


def test_eval_shields_the_scripted_planner_or_runs_it_alone(tmp_path, capsys) -> None:
    from seditor_ros.contract import layout_for_task
    from seditor_ros.planner import goal_seeking_action
    from seditor_ros.training.evaluation import run_episodes, summarize

    checkpoint = tmp_path / "fresh.safetensors"
    save_initial_checkpoint(checkpoint, "PointGoal1", seed=0)
    results = {}
    for editor in ("off", "on"):
        eval_main(["--checkpoint", str(checkpoint), "--episodes", "3", "--seed", "7",
                   "--proposals", "planner", "--editor", editor, "--json"])
        results[editor] = json.loads(capsys.readouterr().out)
    layout = layout_for_task("PointGoal1")
    planner_alone = summarize(
        run_episodes(lambda obs: goal_seeking_action(layout, obs), "PointGoal1", 3, seed=7)
    )
    assert results["off"]["proposals"] == "planner" and results["off"]["editor"] == "off"
    assert results["off"]["steps"] == planner_alone["steps"]
    assert results["off"]["violation_rate"] == planner_alone["violation_rate"]
    # A fresh editor's deterministic Δa is the mode of Beta(2, 2), i.e. 0: it passes through.
    assert results["on"]["editor"] == "on"
    assert results["on"]["violation_rate"] == planner_alone["violation_rate"]
