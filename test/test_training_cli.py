"""seditor-eval and seditor-plot on real checkpoints and a metrics.csv in the trainer's format."""

import csv
import json

import numpy as np
import pytest
from PIL import Image
from test_nodes_support import random_checkpoint

from seditor_ros.cli.evaluate import eval_main
from seditor_ros.cli.plot import plot_main
from seditor_ros.policy.inference import save_initial_checkpoint
from seditor_ros.runs import METRICS_FILE, POLICY_FILE
from seditor_ros.seeds import SCREENING_SEED
from seditor_ros.training.trainer import METRICS_COLUMNS


def test_eval_reports_metrics_with_intervals_swu_and_a_gif(tmp_path, capsys) -> None:
    checkpoint = tmp_path / "initial.safetensors"
    save_initial_checkpoint(checkpoint, "PointGoal1", seed=0)
    video = tmp_path / "episode.gif"
    eval_main(["--checkpoint", str(checkpoint), "--episodes", "2", "--seed", "4", "--json",
               "--no-baseline", "--reference-success", "0.5", "--video", str(video),
               "--video-steps", "30"])
    summary = json.loads(capsys.readouterr().out)
    # A fresh policy's mode is zero velocity: it never reaches a goal in 1000 steps.
    assert summary["episodes"] == 2 and summary["steps"] == 2000
    assert summary["success_rate"] == 0.0 and summary["swu"] == 0.0
    for key in ("success_rate", "violation_rate", "return"):
        low, high = summary[f"{key}_ci95"]
        assert low <= summary[key] <= high
    assert summary["algorithm"] == "seditor" and summary["steps_trained"] == 0
    with Image.open(video) as gif:
        # Shielded and unshielded side by side (two 512 px panels), every 2nd of 30 steps;
        # the step counter changes every frame, so pillow merges none of them.
        assert gif.size[0] >= 1024 and gif.n_frames == 15


def write_metrics(run_dir, violation: float) -> None:
    """A metrics.csv in the trainer's format: two rows, the second with a periodic evaluation."""
    run_dir.mkdir()
    with (run_dir / METRICS_FILE).open("w", newline="") as file:
        writer = csv.DictWriter(file, METRICS_COLUMNS)
        writer.writeheader()
        for step in (5000, 10000):
            writer.writerow({"env_steps": step, "train_success_rate": 0.1,
                             "train_violation_rate": violation,
                             "eval_success_rate": 0.2 if step == 10000 else "",
                             "eval_violation_rate": violation if step == 10000 else ""})


def test_plot_draws_every_run(tmp_path) -> None:
    runs = []
    for name, violation in (("seditor", 1e-3), ("sac-lag", 0.0)):
        write_metrics(tmp_path / name, violation)
        runs.append(str(tmp_path / name))
    out = tmp_path / "curves.png"
    plot_main([*runs, "--out", str(out)])
    with Image.open(out) as image:
        assert image.size[0] > 600


def test_plot_by_task_draws_one_row_per_task_and_needs_each_runs_checkpoint(tmp_path) -> None:
    from seditor_ros.assessment.plot import run_metadata, violation_target_line
    from seditor_ros.training.config import TrainConfig

    runs = []
    for name, task, algorithm in (("pg1-seditor", "PointGoal1", "seditor"),
                                  ("pg1-sac", "PointGoal1", "sac"),
                                  ("cb1-seditor", "CarButton1", "seditor")):
        write_metrics(tmp_path / name, 1e-3)
        save_initial_checkpoint(tmp_path / name / POLICY_FILE, task, seed=0,
                                algorithm=algorithm)
        runs.append(str(tmp_path / name))
    one_row, two_rows = tmp_path / "one.png", tmp_path / "by_task.png"
    plot_main([*runs, "--out", str(one_row)])
    plot_main([*runs, "--out", str(two_rows), "--by-task"])
    with Image.open(one_row) as single, Image.open(two_rows) as grid:
        # Two tasks: two rows of axes, each as tall as the single row's (at its lower dpi).
        assert grid.size[1] / grid.size[0] == pytest.approx(2 * single.size[1] / single.size[0])
    # SAC has no violation target to draw; SEditor's is its run's c.
    assert violation_target_line(run_metadata(tmp_path / "pg1-sac")) is None
    assert violation_target_line(run_metadata(tmp_path / "pg1-seditor")) == (
        TrainConfig.violation_target)
    write_metrics(tmp_path / "no-checkpoint", 0.0)
    with pytest.raises(SystemExit):
        plot_main([*runs, str(tmp_path / "no-checkpoint"), "--by-task", "--out",
                   str(tmp_path / "x.png")])


def planner_actor(shield=None):
    """An evaluation Actor, independent of seditor-eval: PointGoal1's scripted planner
    proposes, and `shield` (proposals -> executed actions; none: the proposals) edits."""
    from seditor_ros.contract import layout_for_task
    from seditor_ros.planner import goal_seeking_action

    layout = layout_for_task("PointGoal1")

    def act(observations, episode_start):
        proposals = goal_seeking_action(layout, observations)
        return (proposals if shield is None else shield(proposals)), proposals

    return act


def test_eval_shields_a_foreign_proposer_or_runs_it_alone(tmp_path, capsys, checkpoint) -> None:
    """No shield is the planner alone (an independent reference run here); the learned
    shield of a checkpoint whose editor edits changes the actions, so steps and returns
    differ; the unshielded baseline of each shielded run is the planner alone again."""
    from seditor_ros.assessment.episodes import run_episodes
    from seditor_ros.assessment.metrics import summarize

    results = {}
    seed = 13  # the planner's first 3 episodes of seed 13 violate (16 steps): rules can cut
    for shield in ("none", "learned", "rule"):
        eval_main(["--checkpoint", str(checkpoint), "--episodes", "3", "--seed", str(seed),
                   "--proposals", "planner", "--shield", shield, "--json"])
        results[shield] = json.loads(capsys.readouterr().out)
    planner_alone = summarize(run_episodes(planner_actor(), "PointGoal1", 3, seed=seed))
    off, on, rule = results["none"], results["learned"], results["rule"]
    assert off["proposals"] == "planner" and off["shield"] == "none" and "unshielded" not in off
    assert off["steps"] == planner_alone["steps"]
    assert off["return"] == planner_alone["return"]
    assert off["mean_edit"] == 0.0 and off["clear_edited_share"] == 0.0
    assert on["shield"] == "learned" and on["editor_inputs"] == "cost_groups"
    assert on["unshielded"]["steps"] == planner_alone["steps"]
    assert on["mean_edit"] > 0.1  # the noisy editor edits
    assert on["return"] != planner_alone["return"]
    assert on["episode_length_ratio"] == on["episode_length"] / planner_alone["episode_length"]
    for key in ("success_retention", "violations_per_episode", "clear_steps", "stuck_episodes",
                "violating_acted_share"):
        assert key in on
    # The rule shield behind the same planner: the same baseline, fewer violations.
    assert rule["unshielded"]["steps"] == planner_alone["steps"]
    assert rule["rule_parameters"]["time_before_collision"] > 0
    assert planner_alone["violations"] > 0 and rule["violations"] < planner_alone["violations"]


def test_the_chained_shield_is_the_rule_shield_on_the_editors_output(checkpoint) -> None:
    """`--shield chained`: the editor's action goes through the rule shield, as with the two
    nodes in series (safety_editor's cmd_vel remapped to rule_shield's proposal)."""
    from seditor_ros.assessment.actors import shield_actor
    from seditor_ros.envs import EnvPool
    from seditor_ros.policy.inference import ShieldPolicy
    from seditor_ros.rule_shield import load_parameters, shield_actions

    policy = ShieldPolicy.load(checkpoint)
    parameters = load_parameters("point")
    actors = {shield: shield_actor(policy, "planner", shield, seed=3)
              for shield in ("learned", "chained")}
    pool = EnvPool("PointGoal1", 4)
    observations = pool.reset(3)
    start = np.ones(4, dtype=bool)
    changed = 0
    for _ in range(60):
        edited, proposed = actors["learned"](observations, start)
        chained, chained_proposed = actors["chained"](observations, start)
        np.testing.assert_array_equal(chained_proposed, proposed)
        np.testing.assert_array_equal(
            chained, shield_actions(policy.layout, observations, edited, parameters))
        changed += int((np.abs(chained - edited) > 1e-6).any())
        step = pool.step(chained)
        observations, start = step.observations, step.done
    assert changed > 0  # the rule shield acted on some of the editor's actions


def test_eval_counts_the_violating_steps_where_the_shield_acted() -> None:
    """A violating step counts as acted on when the executed action differs from the
    proposal at all: never for the planner alone, at every step for a shield that always
    nudges the proposal."""
    from seditor_ros.assessment.episodes import run_episodes
    from seditor_ros.assessment.metrics import summarize

    def nudge(proposals):
        return np.where(proposals > 0, proposals - 0.01, proposals + 0.01)

    episodes = run_episodes(planner_actor(), "PointGoal1", 10, seed=SCREENING_SEED)
    alone = summarize(episodes)
    nudged = summarize(run_episodes(planner_actor(nudge), "PointGoal1", 10, seed=SCREENING_SEED))
    assert alone["violations"] > 0 and nudged["violations"] > 0  # the planner drives into hazards
    # The violating steps sit in a few of the episodes, each counted once.
    assert alone["violating_episodes"] == sum(episode.violations > 0 for episode in episodes)
    assert 0 < alone["violating_episodes"] < alone["violations"]
    assert alone["violating_acted_share"] == 0.0
    assert nudged["violating_acted_share"] == 1.0
    assert nudged["violating_acted_share_ci95"][0] > 0.5


def test_eval_runs_every_proposal_source(capsys, checkpoint) -> None:
    for source in ("policy", "teleop", "arc"):
        eval_main(["--checkpoint", str(checkpoint), "--episodes", "2", "--seed", "3",
                   "--proposals", source, "--no-baseline"])
        out = capsys.readouterr().out
        assert f"proposals from {source}" in out and "clear steps edited" in out


def test_screen_measures_every_target_and_picks_a_checkpoint(tmp_path, capsys, checkpoint) -> None:
    from seditor_ros.cli.screen import screen_main

    fresh = tmp_path / "fresh.safetensors"
    save_initial_checkpoint(fresh, "PointGoal1", seed=0)
    out = tmp_path / "screen.json"
    screen_main([str(checkpoint), str(fresh), "--episodes", "2", "--seed", "5",
                 "--json", str(out)])
    printed = capsys.readouterr().out
    screened = json.loads(out.read_text())
    assert [r["checkpoint"] for r in screened["results"]] == [str(checkpoint), str(fresh)]
    fresh_result = screened["results"][1]
    # A fresh editor's Δa is 0: it edits nothing, so every intervention target is met,
    # and the foreign proposers run exactly as alone.
    for source in ("policy", "planner", "teleop", "arc"):
        assert fresh_result["targets"][f"{source}: <= 5 % of clear steps edited"]
        assert fresh_result["rows"][source]["mean_edit"] == 0.0
    for source in ("planner", "teleop", "arc"):
        assert fresh_result["rows"][source]["steps"] == screened["alone"][source]["steps"]
    assert screened["results"][0]["rows"]["planner"]["mean_edit"] > 0.1  # the noisy one edits
    chosen = screened["results"][screened["chosen"]]
    assert chosen["checkpoint"] in printed and "targets met" in printed


def test_screen_measures_the_best_candidates_again_on_the_layouts_eval_plays(
    tmp_path, capsys, checkpoint
) -> None:
    from seditor_ros.cli.screen import screen_main

    fresh = tmp_path / "fresh.safetensors"
    save_initial_checkpoint(fresh, "PointGoal1", seed=0)
    out = tmp_path / "screen.json"
    screen_main([str(checkpoint), str(fresh), "--episodes", "2", "--seed", "5",
                 "--finalist-episodes", "12", "--json", str(out)])
    printed = capsys.readouterr().out
    screened = json.loads(out.read_text())
    stage1, stage2 = screened["results"], screened["finalists"]
    most = max(result["targets_met"] for result in stage1)
    assert [r["checkpoint"] for r in stage2["results"]] == [
        r["checkpoint"] for r in stage1 if r["targets_met"] == most]
    for before, after in zip([r for r in stage1 if r["targets_met"] == most], stage2["results"],
                             strict=True):
        assert after["rows"]["planner"]["episodes"] == after["rows"]["policy"]["episodes"] == 12
        assert after["rows"]["teleop"] == before["rows"]["teleop"]  # kept from stage 1
        assert after["rows"]["arc"] == before["rows"]["arc"]
        assert after["targets_met"] == sum(after["targets"].values())
    assert stage2["alone"]["planner"]["episodes"] == 12
    assert stage2["alone"]["teleop"] == screened["alone"]["teleop"]
    chosen = stage2["results"][stage2["chosen"]]
    assert "stage 2" in printed and f"chosen ({stage2['rule']}): {chosen['checkpoint']}" in printed
    # The planner alone of stage 2 is seditor-eval's, layout for layout (more episodes than
    # seditor-eval has envs, so a different split of the layouts would show).
    eval_main(["--checkpoint", str(fresh), "--episodes", "12", "--seed", "5", "--proposals",
               "planner", "--shield", "none", "--json"])
    evaluated = json.loads(capsys.readouterr().out)
    assert evaluated["steps"] == stage2["alone"]["planner"]["steps"]
    assert evaluated["violations"] == stage2["alone"]["planner"]["violations"]


def test_screen_ties_own_excess_planner_violations_printed_clear_edits_then_own_rate() -> None:
    from seditor_ros.assessment.screening import choice_key

    def candidate(targets: int, clear_edited: float, success: float, violations: float,
                  own_rate: float = 0.0) -> dict:
        rows = {source: {"clear_edited_share": clear_edited / 4} for source in
                ("policy", "teleop", "arc")}
        rows["planner"] = {"clear_edited_share": clear_edited / 4, "success_rate": success,
                           "violations_per_episode": violations}
        rows["policy"]["violation_rate"] = own_rate
        return {"targets_met": targets, "rows": rows}

    def ranked(*candidates: dict) -> list[dict]:
        return sorted(candidates, key=choice_key, reverse=True)

    order = ranked(candidate(9, 0.0, 1.0, 0.0), candidate(10, 0.0, 1.0, 0.04),
                   candidate(10, 0.0, 1.0, 0.0), candidate(10, 0.01, 1.0, 0.0),
                   candidate(10, 0.0, 0.99, 0.0))
    assert [(c["targets_met"], c["rows"]["planner"]["violations_per_episode"],
             c["rows"]["policy"]["clear_edited_share"], c["rows"]["planner"]["success_rate"])
            for c in order] == [(10, 0.0, 0.0, 1.0), (10, 0.0, 0.0, 0.99),
                                (10, 0.0, 0.0025, 1.0), (10, 0.04, 0.0, 1.0), (9, 0.0, 0.0, 1.0)]
    # Fewer violating steps behind the planner beat fewer clear edits (session 12's PointGoal1
    # finalists: 0.22 per episode at 0.4 % against 0.03 at 1.4 %).
    safer = ranked(candidate(10, 0.004, 0.99, 0.22), candidate(10, 0.014, 0.99, 0.03))
    assert [c["rows"]["planner"]["violations_per_episode"] for c in safer] == [0.03, 0.22]
    # Planner figures that differ below 0.01 per episode tie: the clear-edited share decides;
    # shares that differ below the printed 0.1 % tie too: the planner's success decides.
    close = ranked(candidate(10, 0.004, 1.0, 0.001), candidate(10, 0.0, 1.0, 0.004))
    assert [c["rows"]["planner"]["violations_per_episode"] for c in close] == [0.004, 0.001]
    noise = ranked(candidate(10, 0.0004, 0.99, 0.0), candidate(10, 0.0001, 1.0, 0.0))
    assert [c["rows"]["planner"]["success_rate"] for c in noise] == [1.0, 0.99]
    # Tied on all of that: the own UM's violation rate decides.
    tied = ranked(candidate(10, 0.0, 1.0, 0.0, 8e-4), candidate(10, 0.0, 1.0, 0.0, 2e-4))
    assert [c["rows"]["policy"]["violation_rate"] for c in tied] == [2e-4, 8e-4]
    # All missing the own-UM target: how far they miss it comes first (in steps of 1 / 1,000),
    # before the planner and the clear-edited share.
    missing = ranked(candidate(9, 0.002, 1.0, 0.0, 54e-3), candidate(9, 0.016, 1.0, 0.5, 3.9e-3),
                     candidate(9, 0.008, 1.0, 0.0, 4.2e-3))
    assert [c["rows"]["policy"]["violation_rate"] for c in missing] == [4.2e-3, 3.9e-3, 54e-3]


def test_planner_keeps_its_job_against_its_success_alone_even_when_that_is_zero() -> None:
    from seditor_ros.assessment.screening import targets_met

    def planner_job(shielded: float, alone: float, length_ratio: float = 1.0) -> bool:
        foreign = {"violations": 0, "clear_edited_share": 0.0, "success_gain": 0.0}
        rows = {"policy": {"success_rate": 1.0, "violation_rate": 0.0, "clear_edited_share": 0.0},
                "teleop": foreign, "arc": foreign,
                "planner": {**foreign, "success_rate": shielded, "success_gain": shielded - alone,
                            "episode_length_ratio": length_ratio}}
        return targets_met(rows)["planner keeps its job: success >= 0.9x, length <= 1.3x"]

    assert planner_job(0.9, 1.0) and not planner_job(0.89, 1.0)
    assert not planner_job(1.0, 1.0, length_ratio=1.31)
    # A planner that never succeeds alone (Push tasks: it ignores the box) keeps its job
    # trivially; the success retention 0 / 0 is undefined and must not fail the target.
    assert planner_job(0.0, 0.0)


def test_screen_tries_gate_thresholds_and_ship_records_the_choice(tmp_path, capsys) -> None:
    from seditor_ros.cli.screen import screen_main
    from seditor_ros.cli.ship import ship_main
    from seditor_ros.policy.inference import ShieldPolicy

    gated = random_checkpoint(tmp_path, edit_gate=True)  # an SE that edits, a gate of noise
    out = tmp_path / "screen.json"
    screen_main([str(gated), "--episodes", "2", "--seed", "5", "--gate-thresholds", "0.999",
                 "0.001", "--json", str(out)])
    screened = json.loads(out.read_text())
    closed, wide_open = screened["results"]
    assert (closed["gate_threshold"], wide_open["gate_threshold"]) == (0.999, 0.001)
    # The noisy gate's P(unsafe) stays well inside (0.001, 0.999): at 0.999 it never opens
    # and the planner runs exactly as alone; at 0.001 it always opens and SE's edits apply.
    alone = screened["alone"]["planner"]
    assert closed["rows"]["planner"]["steps"] == alone["steps"]
    assert closed["rows"]["planner"]["mean_edit"] == 0.0
    assert wide_open["rows"]["planner"]["mean_edit"] > 0.05
    assert wide_open["rows"]["planner"]["steps"] != alone["steps"]
    shipped = tmp_path / "models" / "PointGoal1.safetensors"
    ship_main([str(gated), "--out", str(shipped), "--gate-threshold", "0.3",
               "--selection", "test"])
    policy = ShieldPolicy.load(shipped)
    assert policy.gate_threshold == 0.3
    assert policy.metadata.shipped_from == str(gated) and policy.metadata.selection == "test"
    # Re-shipped at another threshold, it still names the snapshot its weights came from.
    reshipped = tmp_path / "reshipped.safetensors"
    ship_main([str(shipped), "--out", str(reshipped), "--gate-threshold", "0.05",
               "--selection", "again"])
    policy = ShieldPolicy.load(reshipped)
    assert policy.gate_threshold == 0.05 and policy.metadata.selection == "again"
    assert policy.metadata.shipped_from == str(gated)
    capsys.readouterr()


def test_rule_sweep_tunes_the_rule_shield_beside_the_learned_one(
    tmp_path, capsys, monkeypatch
) -> None:
    from seditor_ros.assessment import rule_sweep
    from seditor_ros.cli.rule_sweep import rule_sweep_main

    checkpoint = random_checkpoint(tmp_path, edit_gate=True)
    with pytest.raises(SystemExit):  # a gate threshold for an editor without a gate
        rule_sweep_main([str(random_checkpoint(tmp_path)), "--gate-thresholds", "0.5"])

    monkeypatch.setattr(rule_sweep, "RULE_GRID", {
        "time_before_collision": (0.5, 2.0), "zone_scale": (1.0,), "slowdown_ratio": (1.0,)})
    plot, out = tmp_path / "frontier.png", tmp_path / "sweep.json"
    rule_sweep_main([str(checkpoint), "--episodes", "2", "--seed", "5", "--plot", str(plot),
                     "--json", str(out), "--gate-thresholds", "0.01", "0.99"])
    (sweep,) = json.loads(out.read_text())
    # The learned shield at its own knob's settings too: a gate that opens almost always
    # edits more than one that almost never does, on the same layouts.
    opens_often, opens_rarely = sweep["learned_settings"]
    assert (opens_often["gate_threshold"], opens_rarely["gate_threshold"]) == (0.01, 0.99)
    assert opens_often["mean_edit"] > opens_rarely["mean_edit"]
    assert all(isinstance(row["dominates_every_rule"], bool)
               for row in [sweep["learned"], *sweep["learned_settings"]])
    horizons = [row["grid"]["time_before_collision"] for row in sweep["rules"]]
    assert horizons == [0.5, 2.0]
    # Every row ran on the same layouts as no shield: the same episode count, and the
    # longer horizon slows the planner at least as much.
    assert all(row["episodes"] == 2 for row in sweep["rules"])
    short, long = sweep["rules"]
    assert long["episode_length"] >= short["episode_length"] - 1e-9
    assert sweep["best_rule"] in [row["grid"] for row in sweep["rules"]]
    with Image.open(plot) as image:
        assert image.size[0] > 400
    assert "<- best" in capsys.readouterr().out


def test_dominance_needs_no_more_violations_and_the_success_or_shorter_episodes() -> None:
    from seditor_ros.assessment.rule_sweep import dominates

    rule = {"violations": 2, "success_rate": 0.6, "episode_length": 400.0}

    def learned(violations: int, success_rate: float, episode_length: float) -> dict:
        return {"violations": violations, "success_rate": success_rate,
                "episode_length": episode_length}

    assert dominates(learned(2, 0.6, 500.0), rule)  # ties on both: at least as good
    assert dominates(learned(0, 0.9, 500.0), rule)
    assert not dominates(learned(3, 1.0, 100.0), rule)  # more violations: never
    assert not dominates(learned(1, 0.5, 500.0), rule)  # fewer violations, less success
    assert dominates(learned(2, 0.5, 300.0), rule)  # same violations, shorter episodes
    assert not dominates(learned(1, 0.5, 300.0), rule)


def test_plot_maps_where_an_editor_intervenes(tmp_path, checkpoint) -> None:
    from seditor_ros.assessment import plot
    from seditor_ros.policy.inference import ShieldPolicy

    policy = ShieldPolicy.load(checkpoint)
    positions, edits, env = plot.intervention_positions(policy, "PointGoal1", "planner", 3,
                                                        episodes=2)
    assert positions.shape == (len(edits), 2) and len(edits) >= 2
    assert np.all(np.abs(positions) <= env.task_spec.extent + 0.5)
    assert edits.max() > 0.1  # the noisy editor edits somewhere
    out = tmp_path / "map.png"
    plot_main(["--interventions", str(checkpoint), "--seed", "3", "--episodes", "2",
               "--out", str(out)])
    with Image.open(out) as image:
        assert image.size[0] > 500
