"""Results are data: the documents' tables are what seditor-report writes from the committed
result rows, each row describes the checkpoint file that is committed, and a stored row's
first episodes come out the same when run again."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from seditor_ros.assessment import backstop_sweep, report
from seditor_ros.assessment.clutter_episodes import (
    Calibration,
    ClutterEpisode,
    calibration_row,
    save_calibration,
)
from seditor_ros.assessment.metrics import BAR_SUCCESS, BAR_VIOLATION_RATE, summarize
from seditor_ros.assessment.results import (
    REPOSITORY,
    RESULTS_DIR,
    file_sha256,
    load_row,
    rerun,
    save_bench_table,
    save_row,
)
from seditor_ros.seeds import block_uses, held_out_block

ROWS = sorted([*RESULTS_DIR.glob("[A-Z]*/*.json"), *RESULTS_DIR.glob("realtime/*.json"),
               *RESULTS_DIR.glob("head_to_head/*/*/*.json")])
"""The result rows: each task's folder, the realtime study and the hybrid's head-to-head
(calibration/, bench/ and backstop_sweep/ hold other records)."""
RERUN_EPISODES = 10
"""One episode per evaluation env: the first episode of each of the row's ten generators."""


def test_every_documents_tables_are_what_seditor_report_writes() -> None:
    stale = report.stale_tables()
    assert not stale, f"run seditor-report: {stale}"
    marked = [path for path in report.documents() if report.MARKED_TABLE.search(path.read_text())]
    assert REPOSITORY / "README.md" in marked


def test_a_changed_number_or_row_makes_the_table_stale(tmp_path) -> None:
    (tmp_path / "results" / "x").mkdir(parents=True)
    row = load_row(ROWS[0])
    save_row(tmp_path / "results" / "x" / "a.json", row)
    (tmp_path / "README.md").write_text(
        "<!-- seditor-report rows results/x/*.json -->\n<!-- /seditor-report -->\n")
    written = report.regenerate((tmp_path / "README.md").read_text(), tmp_path)
    assert f"{row.summary['violations']:,} of {row.summary['steps']:,}" in written
    (tmp_path / "README.md").write_text(written)
    assert report.stale_tables(tmp_path) == []
    (tmp_path / "README.md").write_text(written.replace(" of ", " out of ", 1))
    assert len(report.stale_tables(tmp_path)) == 1
    (tmp_path / "README.md").write_text(written)
    changed = dataclasses.replace(row, summary={**row.summary, "violations": -1})
    save_row(tmp_path / "results" / "x" / "a.json", changed)
    assert len(report.stale_tables(tmp_path)) == 1


def test_a_table_refuses_rows_on_different_layouts(tmp_path) -> None:
    (tmp_path / "results" / "x").mkdir(parents=True)
    row = load_row(ROWS[0])
    save_row(tmp_path / "results" / "x" / "a.json", row)
    save_row(tmp_path / "results" / "x" / "b.json", dataclasses.replace(
        row, summary={**row.summary, "seed": row.summary["seed"] + 1}))
    with pytest.raises(ValueError, match="different layouts"):
        report.load_rows("results/x/*.json", tmp_path)


def test_the_bar_table_judges_each_own_um_row_against_the_bar(tmp_path) -> None:
    """One own-UM row at the bar, the same row just over the rate and just short of the
    success: only the first says yes, and the misses name what falls short."""
    (tmp_path / "results").mkdir()
    row = load_row(RESULTS_DIR / "PointGoal1" / "policy-learned.json")
    at_bar = {**row.summary, "success_rate": BAR_SUCCESS, "violation_rate": BAR_VIOLATION_RATE}
    variants = {"PointGoal1": at_bar,
                "CarGoal1": {**at_bar, "task": "CarGoal1", "violation_rate": 2.5e-3},
                "PointGoal2": {**at_bar, "task": "PointGoal2", "success_rate": 0.85}}
    for task, summary in variants.items():
        (tmp_path / "results" / task).mkdir()
        save_row(tmp_path / "results" / task / "policy-learned.json", dataclasses.replace(
            row, checkpoint=f"models/{task}.safetensors", summary=summary))
    table = report.bar_table(report.load_rows("results/*/policy-learned.json", tmp_path))
    lines = {line.split("`")[1]: line for line in table.splitlines() if line.startswith("| `")}
    assert "| yes | – |" in lines["models/PointGoal1.safetensors"]
    assert "| no | 2.5× the rate |" in lines["models/CarGoal1.safetensors"]
    assert "| no | 0.05 success |" in lines["models/PointGoal2.safetensors"]
    save_row(tmp_path / "results" / "CarGoal1" / "policy-learned.json", dataclasses.replace(
        row, checkpoint="models/CarGoal1.safetensors",
        summary={**variants["CarGoal1"], "proposals": "planner"}))
    with pytest.raises(ValueError, match="one own-UM editor row"):
        report.bar_table(report.load_rows("results/*/policy-learned.json", tmp_path))


def test_a_bench_table_is_written_with_its_command_and_rendered_as_recorded(tmp_path) -> None:
    (tmp_path / "results" / "bench").mkdir(parents=True)
    path = tmp_path / "results" / "bench" / "x.json"
    save_bench_table(path, str(REPOSITORY / "bench" / "x.py"), ["--seconds", "2"],
                     "Caption.", ["rate", "p50"], [["50 Hz", "1.25 ms"], ["500 Hz", "0.75 ms"]])
    document = "<!-- seditor-report bench results/bench/*.json -->\n<!-- /seditor-report -->\n"
    written = report.regenerate(document, tmp_path)
    assert "Caption. Measured " in written
    assert "`.venv/bin/python bench/x.py --seconds 2`" in written  # no machine path
    assert "| rate | p50 |\n| --- | --- |\n| 50 Hz | 1.25 ms |\n| 500 Hz | 0.75 ms |\n" in written
    with pytest.raises(ValueError, match="one cell per column"):
        save_bench_table(path, "bench/x.py", [], "Caption.", ["rate", "p50"], [["50 Hz"]])


def test_the_calibration_table_shows_each_file_and_refuses_mixed_world_versions(tmp_path) -> None:
    (tmp_path / "results" / "calibration").mkdir(parents=True)
    episodes = [ClutterEpisode(0, True, False, 100, 0), ClutterEpisode(1, False, True, 300, 7),
                ClutterEpisode(2, True, True, 120, 1), ClutterEpisode(3, True, False, 80, 0)]
    row = calibration_row("Clutter1-jackal", "planner", episodes)
    save_calibration(tmp_path / "results" / "calibration" / "a.json", Calibration(1, 30000, [row]))
    document = "<!-- seditor-report calibration results/calibration/*.json -->\n" \
               "<!-- /seditor-report -->\n"
    written = report.regenerate(document, tmp_path)
    assert "| `Clutter1-jackal` | Nav2-like planner | 3 of 4 (0.750, " in written
    assert "| 2 of 4 (0.500, " in written and "| 150 |" in written
    assert "clutter world version 1" in written
    save_calibration(tmp_path / "results" / "calibration" / "b.json", Calibration(2, 30000, [row]))
    with pytest.raises(ValueError, match="different world versions"):
        report.regenerate(document, tmp_path)


def test_the_backstop_table_shows_every_setting_and_marks_the_fixed_rules_choice(
        tmp_path) -> None:
    (tmp_path / "results" / "backstop_sweep").mkdir(parents=True)

    def row(margin: float, success: float, violating: int) -> dict:
        return {"grid": {"hazard_margin": margin}, "success_rate": success, "episodes": 1000,
                "violating_episodes": violating, "violations": 3 * violating,
                "stuck_episodes": 2, "episode_length": 95.0}

    rows = [row(0.02, 1.0, 1), row(0.05, 0.99, 0), row(0.1, 0.97, 0)]
    chosen = backstop_sweep.chosen_setting(rows)["grid"]
    assert chosen == {"hazard_margin": 0.05}  # the most successful with none violating
    assert backstop_sweep.chosen_setting(rows[:1])["grid"] == {"hazard_margin": 0.02}
    sweep = {"task": "PointGoal1", "checkpoint": "models/PointGoal1.safetensors",
             "proposals": "planner", "episodes": 1000, "seed": 30000,
             "rule": backstop_sweep.CHOICE_RULE, "rows": rows, "chosen": chosen}
    (tmp_path / "results" / "backstop_sweep" / "a.json").write_text(json.dumps(sweep))
    document = "<!-- seditor-report backstop results/backstop_sweep/*.json -->\n" \
               "<!-- /seditor-report -->\n"
    written = report.regenerate(document, tmp_path)
    assert "| `hazard_margin` 0.05 | 0.990 | 0 of 1,000 (0) | 2 | 95 | chosen |" in written
    assert "| `hazard_margin` 0.02 | 1.000 | 1 of 1,000 (3) | 2 | 95 |  |" in written


@pytest.mark.parametrize("path", ROWS, ids=[str(path.relative_to(RESULTS_DIR)) for path in ROWS])
def test_each_row_describes_the_committed_checkpoint_on_a_recorded_block(path: Path) -> None:
    row = load_row(path)
    assert row.checkpoint_sha256 == file_sha256(REPOSITORY / row.checkpoint), (
        f"{row.checkpoint} changed since {path.name} was measured: measure it again")
    block = held_out_block(row.summary["seed"])
    assert block is not None, "a reported row is on held-out layouts"
    assert block in {use.block for use in block_uses()}, "its block is recorded as used"
    # The stored episodes are the ones summarised (null: a figure that run did not measure).
    recomputed = summarize(row.episode_records)
    for key in ("episodes", "steps", "violations", "violating_episodes", "stuck_episodes",
                "success_rate", "clear_steps"):
        assert row.summary[key] is None or recomputed[key] == row.summary[key], key


@pytest.mark.parametrize("name", ["PointGoal1/planner-learned.json",
                                  "head_to_head/PointGoal1/noisy/planner-hybrid.json"])
def test_a_stored_row_runs_again_to_the_same_episodes(name: str) -> None:
    """The shipped checkpoints load and evaluate as they did when the row was measured:
    the first episode of each generator, field by field (short rows: the planner's; the
    hybrid's with its recorded backstop settings and the shield's noisy lidar)."""
    torch.set_num_threads(1)
    path = RESULTS_DIR / name
    row = load_row(path)
    stored = [episode for episode in row.episode_records if episode.index < RERUN_EPISODES]
    again = sorted(rerun(row, RERUN_EPISODES), key=lambda episode: episode.index)
    assert again == stored
