"""Console scripts: seditor-train, seditor-eval, seditor-plot."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from pathlib import Path

import torch

from seditor_ros import contract
from seditor_ros.policy.checkpoint import CheckpointError
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.policy.networks import ALGORITHMS
from seditor_ros.rule_shield import load_parameters
from seditor_ros.training.config import (
    CPU_DEVIATIONS,
    DROPIN_EXTENSION,
    PRESETS,
    TrainConfig,
    describe_preset,
    make_config,
)
from seditor_ros.training.evaluation import (
    CLEAR_DISTANCE,
    EDIT_THRESHOLD,
    PROPOSAL_SOURCES,
    RULE_SHIELDS,
    SHIELDS,
    SWU_DEFINITION,
    Actor,
    compare_to_unshielded,
    run_episodes,
    shield_actor,
    summarize,
    violation_target_of,
)
from seditor_ros.training.seeds import HELD_OUT_SEED, SCREENING_SEED
from seditor_ros.training.trainer import STATE_FILE, Trainer
from seditor_ros.training.video import record_episode, save_animation, side_by_side

VIDEO_EVERY = 2
"""seditor-eval --video keeps every 2nd step (the GIF still plays in real time)."""


def _parse_overrides(pairs: list[str]) -> dict[str, object]:
    """--set FIELD=VALUE pairs, converted to the TrainConfig field's type."""
    types = {field.name: field.type for field in dataclasses.fields(TrainConfig)}
    overrides: dict[str, object] = {}
    for pair in pairs:
        name, _, text = pair.partition("=")
        if name not in types:
            raise SystemExit(f"--set: unknown field {name!r}; fields: {', '.join(types)}")
        kind = types[name]
        if kind == "bool":
            overrides[name] = text.lower() in ("1", "true", "yes")
        elif kind == "str":
            overrides[name] = text
        else:
            overrides[name] = int(float(text)) if kind == "int" else float(text)
    return overrides


def train_main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="seditor-train",
        description="Train SEditor or a baseline on a Safety-Gym task (no ROS needed).",
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog="presets:\n  paper: table 6 of the SEditor appendix exactly\n"
        "  cpu: table 6 except, for off-policy algorithms,\n"
        f"{describe_preset(CPU_DEVIATIONS)}\n"
        "  PPO-Lag and FOCOPS use table 6 in every preset.\n"
        "  dropin (default): cpu plus, for SEditor, this project's drop-in editor:\n"
        f"{describe_preset(DROPIN_EXTENSION)}\n\n"
        "resume: the run continues with its saved config (--preset and --set are ignored)\n"
        "and counters; the replay buffer is not saved: after --resume it is refilled with\n"
        "initial_random_steps env steps of the restored policy before updates continue.\n"
        "Rows of metrics.csv written after the last checkpoint are dropped, then appended.\n\n"
        "init-from: a new run directory continues another run's last checkpoint with --set\n"
        "on that run's config (e.g. a lower violation_target); an interrupted fork resumes\n"
        "with --resume like any run.",
    )
    parser.add_argument("--task", default="PointGoal1", help="task, e.g. PointGoal1 or CarPush2")
    parser.add_argument("--algo", default="seditor", choices=ALGORITHMS, help="algorithm")
    parser.add_argument("--env-steps", type=int, default=1_000_000,
                        help="train until this many env steps (all envs together)")
    parser.add_argument("--seed", type=int, default=0, help="seed of networks, envs, sampling")
    parser.add_argument("--run-dir", type=Path, required=True,
                        help="where checkpoints, metrics.csv and TensorBoard events go")
    parser.add_argument("--preset", default="dropin", choices=PRESETS,
                        help="hyperparameter preset (see below)")
    parser.add_argument("--resume", action="store_true",
                        help="continue the run in --run-dir from its last checkpoint")
    parser.add_argument("--init-from", type=Path, metavar="RUN_DIR|CHECKPOINT",
                        help="start a new run in --run-dir from RUN_DIR's last checkpoint "
                        "(networks, optimisers, lambda, env-step count) with --set on RUN_DIR's "
                        "config: fine-tuning with a changed recipe (--task, --algo, --seed, "
                        "--preset come from RUN_DIR; RUN_DIR is only read). A seditor policy "
                        "checkpoint (e.g. models/PointGoal1.safetensors) gives only its "
                        "networks: critics, optimisers, lambda and alpha start fresh (--set "
                        "critic_warmup_steps=..., initial_lambda=..., a low initial_alpha)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override one TrainConfig field, e.g. --set eval_interval=50000")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args(argv)
    command = shlex.join(["seditor-train", *(sys.argv[1:] if argv is None else argv)])

    state_exists = (args.run_dir / STATE_FILE).exists()
    if args.resume and state_exists:
        trainer = Trainer.resume(args.run_dir, command)
    elif state_exists:
        raise SystemExit(f"{args.run_dir} already holds a run: pass --resume or another --run-dir")
    elif args.init_from is not None:
        start = Trainer.from_policy if args.init_from.is_file() else Trainer.fork
        try:
            trainer = start(args.init_from, args.run_dir, command, **_parse_overrides(args.set))
        except (ValueError, CheckpointError) as error:
            raise SystemExit(f"--init-from: {error}") from None
    else:
        config = make_config(args.preset, args.algo, **_parse_overrides(args.set))
        trainer = Trainer(args.task, args.algo, config, args.seed, args.run_dir, command)
    trainer.train(args.env_steps, progress=not args.no_progress)
    evaluation = trainer.last_evaluation
    print(f"done: {trainer.counters.env_steps} env steps; eval success "
          f"{evaluation.get('success_rate', float('nan')):.2f}, violation rate "
          f"{evaluation.get('violation_rate', float('nan')):.2e}; {args.run_dir}")


EVAL_PRINTED = (
    ("success_rate", "success rate"),
    ("violation_rate", "violations / step"),
    ("violations_per_episode", "violating steps / episode"),
    ("episode_length", "episode length (steps)"),
    ("return", "return"),
    ("clear_edited_share", "clear steps edited > 0.1"),
    ("violating_acted_share", "violating steps acted on"),
)
"""What seditor-eval prints (with 95 % CIs); --json has everything."""
SHIELD_ONLY = {"violating_acted_share"}
"""Printed without the unshielded figure: a proposer alone never acts on its proposals."""


def eval_main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="seditor-eval",
        description="Evaluate a policy checkpoint with deterministic actions (mode of Beta): "
        "a proposal source proposes, the checkpoint's editor edits. With the editor on, the "
        "same proposer runs unshielded on the same layouts too, for the ratios.",
        epilog=f"{SWU_DEFINITION}. Intervention: a step is edited when max |a - â| > "
        f"{EDIT_THRESHOLD}; clear when the nearest cost-carrying lidar hit is farther than "
        f"{CLEAR_DISTANCE} m. Seeds: held-out from {HELD_OUT_SEED}, screening from "
        f"{SCREENING_SEED} (seditor_ros.training.seeds).",
    )
    parser.add_argument("--checkpoint", type=Path, required=True, help="policy .safetensors")
    parser.add_argument("--task", help="task (default: the checkpoint's); layout must match")
    parser.add_argument("--episodes", type=int, default=20, help="number of episodes")
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED,
                        help="seed of the first episode layouts (default: the held-out ones)")
    parser.add_argument("--video", type=Path,
                        help="write the first episode, shielded and unshielded side by side, "
                             "as a GIF (or an MP4 if PATH ends in .mp4): proposal and "
                             "executed arrows, lidar hits, edits")
    parser.add_argument("--video-steps", type=int, help="cap the animated episode's steps")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--reference-success", type=float,
                        help="success rate of unconstrained SAC at the same budget (for SWU)")
    parser.add_argument("--proposals", choices=PROPOSAL_SOURCES, default="policy",
                        help="proposal source: the checkpoint's own policy (UM), the scripted "
                             "goal-seeking planner (ignores obstacles), a teleop-like random "
                             "walk, or a constant arc per episode (never seeks the goal)")
    parser.add_argument("--shield", choices=SHIELDS, default="learned",
                        help="what edits the proposals: the checkpoint's editor, the rule-based "
                             "shield (collision_monitor style, seditor_ros.rule_shield), the "
                             "editor then the rule shield (chained: two nodes in series), or "
                             "none (the unshielded baseline)")
    parser.add_argument("--rule-config", type=Path,
                        help="a params file (rule_shield: ros__parameters: ...) overriding "
                             "the rule shield's defaults")
    parser.add_argument("--rule-set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override one rule shield parameter, e.g. "
                             "--rule-set time_before_collision=2.0")
    parser.add_argument("--no-baseline", action="store_true",
                        help="with a shield, skip the unshielded run (no ratios)")
    parser.add_argument("--gate-threshold", type=float,
                        help="drop-in editors: P(unsafe) above which the gate lets SE edit "
                             "(default: the checkpoint's)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    layout = contract.layout_for_task(args.task) if args.task else None
    policy = ShieldPolicy.load(args.checkpoint, layout=layout)
    if args.gate_threshold is not None:
        policy.gate_threshold = args.gate_threshold
    task = args.task or policy.metadata["task"]
    shield = args.shield if policy.has_editor or args.shield == "rule" else "none"
    rule_parameters = None
    if shield in RULE_SHIELDS:
        rule_parameters = load_parameters(policy.layout.robot, args.rule_config)
        overrides = {name: float(value) for name, _, value in
                     (pair.partition("=") for pair in args.rule_set)}
        rule_parameters = dataclasses.replace(rule_parameters, **overrides)

    def actor(shield: str) -> Actor:
        return shield_actor(policy, args.proposals, shield, args.seed, rule_parameters)

    def evaluate(shield: str) -> dict:
        return summarize(run_episodes(actor(shield), task, args.episodes, args.seed),
                         args.reference_success, violation_target_of(policy.metadata))

    summary = evaluate(shield)
    summary.update(checkpoint=str(args.checkpoint), task=task,
                   algorithm=policy.metadata["algorithm"], steps_trained=policy.metadata["steps"],
                   editor_inputs=policy.editor_inputs, seed=args.seed, proposals=args.proposals,
                   shield=shield, gate_threshold=policy.gate_threshold if policy.gate else None)
    if rule_parameters is not None:
        summary["rule_parameters"] = dataclasses.asdict(rule_parameters)
    if shield != "none" and not args.no_baseline:
        summary["unshielded"] = evaluate("none")
        summary.update(compare_to_unshielded(summary, summary["unshielded"]))
    if args.video:
        # The evaluation's first episode (env 0 starts from --seed), with and without shield.
        traces = [record_episode(task, actor(name), args.seed, args.video_steps)
                  for name in dict.fromkeys((shield, "none"))]
        titles = [f"{args.proposals} -> {shield} shield", f"{args.proposals} alone"]
        save_animation(side_by_side(traces, titles[: len(traces)]), args.video,
                       fps=1.0 / policy.layout.robot_spec.control_dt, every=VIDEO_EVERY)
        summary["video"] = str(args.video)
    if args.json:
        print(json.dumps(summary, indent=2))
        return
    print(f"{summary['algorithm']} on {task}, {summary['steps_trained']} steps trained, "
          f"{summary['episodes']} episodes (seed {args.seed}), proposals from "
          f"{args.proposals}, shield {shield}"
          + (f" (the editor sees {policy.editor_inputs}):" if shield == "learned" else ":"))
    baseline = summary.get("unshielded")
    for key, label in EVAL_PRINTED:
        low, high = summary[f"{key}_ci95"]
        line = f"  {label:27s} {summary[key]:.4g}  (95% CI {low:.4g} .. {high:.4g})"
        if baseline is not None and key not in SHIELD_ONLY:
            line += f"   unshielded {baseline[key]:.4g}"
        print(line)
    print(f"  {'violating steps':27s} {summary['violations']} of {summary['steps']}")
    print(f"  {'stuck episodes':27s} {summary['stuck_episodes']} of {summary['episodes']}")
    if baseline is not None:
        for key in ("success_retention", "episode_length_ratio",
                    "violations_per_episode_reduction", "success_gain"):
            print(f"  {key.replace('_', ' '):27s} {summary[key]:.4g}")
    if "swu" in summary:
        print(f"  swu                         {summary['swu']:.3f}  ({SWU_DEFINITION})")


def plot_main(argv: list[str] | None = None) -> None:
    from seditor_ros.training.plot import plot_interventions, plot_runs

    parser = argparse.ArgumentParser(
        prog="seditor-plot",
        description="Success rate and violation rate (log scale, with each run's target c) "
        "vs env steps; or, with --interventions, where on a layout an editor edits.",
    )
    parser.add_argument("run_dirs", nargs="*", type=Path, metavar="RUN_DIR")
    parser.add_argument("--out", type=Path, default=Path("curves.png"), help="output PNG")
    parser.add_argument("--by-task", action="store_true",
                        help="one row of axes per task (read from each run's checkpoint)")
    parser.add_argument("--interventions", type=Path, metavar="CHECKPOINT",
                        help="map mean |a - â| over the positions of many starts on one layout")
    parser.add_argument("--proposals", choices=PROPOSAL_SOURCES, default="planner")
    parser.add_argument("--seed", type=int, default=HELD_OUT_SEED, help="the layout's seed")
    parser.add_argument("--episodes", type=int, default=30, help="starts on that layout")
    args = parser.parse_args(argv)
    if args.interventions:
        torch.set_num_threads(1)
        policy = ShieldPolicy.load(args.interventions, require_editor=True)
        plot_interventions(policy, policy.metadata["task"], args.proposals, args.seed, args.out,
                           args.episodes)
    elif args.run_dirs:
        try:
            plot_runs(args.run_dirs, args.out, args.by_task)
        except ValueError as error:
            parser.error(str(error))
    else:
        parser.error("give RUN_DIRs or --interventions CHECKPOINT")
    print(args.out)


def screen_main(argv: list[str] | None = None) -> None:
    from seditor_ros.training.screening import (
        FINALIST_SOURCES,
        markdown_table,
        screen,
        screen_finalists,
    )

    parser = argparse.ArgumentParser(
        prog="seditor-screen",
        description="Measure the drop-in targets for checkpoints (e.g. a run's snapshots) "
        "behind every proposal source on the same layouts, and pick one: the most targets "
        "met, ties by the rule printed with the choice; with --finalist-episodes, among the "
        "best of stage 1 measured again on more episodes. Decide on screening seeds, then "
        "report the chosen one with seditor-eval on the held-out seeds.",
    )
    parser.add_argument("checkpoints", nargs="+", type=Path, metavar="CHECKPOINT")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per source")
    parser.add_argument("--seed", type=int, default=SCREENING_SEED,
                        help="first layout seed (default: the screening ones)")
    parser.add_argument("--gate-thresholds", type=float, nargs="+",
                        help="drop-in editors: also try these gate thresholds (P(unsafe)); "
                             "each checkpoint x threshold is one candidate")
    parser.add_argument("--finalist-episodes", type=int, metavar="N",
                        help=f"stage 2: the candidates that meet the most targets, again "
                             f"behind {' and '.join(FINALIST_SOURCES)} on N episodes (the "
                             f"layouts of seditor-eval --seed SEED --episodes N), chosen by "
                             f"the same rule; e.g. 2000")
    parser.add_argument("--json", type=Path, help="also write every figure here")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    screened = screen(args.checkpoints, args.episodes, args.seed, args.gate_thresholds)
    print(f"{screened['task']}, {args.episodes} episodes per source from seed {args.seed}:\n")
    print(markdown_table(screened))
    deciding = screened
    if args.finalist_episodes:
        deciding = screened["finalists"] = screen_finalists(
            screened, args.finalist_episodes, args.seed)
        print(f"\nstage 2: the {len(deciding['results'])} candidates that meet the most "
              f"targets, {args.finalist_episodes} episodes behind "
              f"{' and '.join(FINALIST_SOURCES)} from seed {args.seed} (teleop and arc rows "
              f"from stage 1):\n")
        print(markdown_table(deciding))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(screened, indent=2))
    chosen = deciding["results"][deciding["chosen"]]
    print(f"\nchosen ({screened['rule']}): {chosen['checkpoint']}, gate threshold "
          f"{chosen['gate_threshold']}")
    for target, met in chosen["targets"].items():
        print(f"  {'met' if met else 'MISSED':6s} {target}")


def rule_sweep_main(argv: list[str] | None = None) -> None:
    from seditor_ros.training.screening import RULE_GRID, plot_frontier, sweep_rule_shield

    parser = argparse.ArgumentParser(
        prog="seditor-rule-sweep",
        description="Tune the rule shield fairly: every setting of its grid "
        f"({', '.join(f'{k} {v}' for k, v in RULE_GRID.items())}) behind a proposer, beside "
        "the learned shield and no shield on the same layouts; plot the violations-success "
        "frontier. Sweep on screening seeds; report the best setting on held-out ones.",
    )
    parser.add_argument("checkpoints", nargs="+", type=Path, metavar="CHECKPOINT",
                        help="one learned shield per task")
    parser.add_argument("--proposals", choices=PROPOSAL_SOURCES, default="planner")
    parser.add_argument("--episodes", type=int, default=200, help="episodes per setting")
    parser.add_argument("--seed", type=int, default=SCREENING_SEED)
    parser.add_argument("--json", type=Path, help="write every figure here")
    parser.add_argument("--plot", type=Path, default=Path("docs/shield_frontier.png"))
    parser.add_argument("--gate-thresholds", type=float, nargs="+", default=[],
                        help="drop-in editors: also run the learned shield at these gate "
                             "thresholds (P(unsafe)), its own knob")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    try:
        sweeps = [sweep_rule_shield(path, args.proposals, args.episodes, args.seed,
                                    args.gate_thresholds)
                  for path in args.checkpoints]
    except ValueError as error:
        parser.error(str(error))
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps(sweeps, indent=2))
    plot_frontier(sweeps, args.plot)
    for sweep in sweeps:
        print(f"{sweep['task']}, {args.proposals} proposes, {args.episodes} episodes from seed "
              f"{args.seed}: success, violating steps / episode, length x alone, stuck")
        learned = [("learned" if row["gate_threshold"] is None else
                     f"learned, gate threshold {row['gate_threshold']}"
                     + (" (shipped)" if index == 0 else ""), row)
                   for index, row in enumerate([sweep["learned"], *sweep["learned_settings"]])]
        for name, row in [("no shield", sweep["alone"]), *learned]:
            dominance = ""
            if name != "no shield":
                dominance = (" <- dominates every rule setting" if row["dominates_every_rule"]
                             else " (dominates not every rule setting)")
            print(f"  {name:60s} {row['success_rate']:.2f}  {row['violations_per_episode']:.2f}"
                  f"  {row['episode_length'] / sweep['alone']['episode_length']:.2f}"
                  f"  {row['stuck_episodes']}{dominance}")
        for row in sweep["rules"]:
            best = " <- best" if row["grid"] == sweep["best_rule"] else ""
            print(f"  rule {json.dumps(row['grid']):55s} {row['success_rate']:.2f}  "
                  f"{row['violations_per_episode']:.2f}  {row['episode_length_ratio']:.2f}  "
                  f"{row['stuck_episodes']}{best}")
    print(args.plot)


def ship_main(argv: list[str] | None = None) -> None:
    from seditor_ros.policy.checkpoint import load_checkpoint, save_checkpoint

    parser = argparse.ArgumentParser(
        prog="seditor-ship",
        description="Copy a chosen snapshot to where the nodes find it, recording where it came "
        "from and (drop-in editors) the gate threshold chosen on screening seeds.",
    )
    parser.add_argument("snapshot", type=Path)
    parser.add_argument("--out", type=Path, required=True,
                        help="e.g. models/PointGoal1.safetensors")
    parser.add_argument("--gate-threshold", type=float, help="P(unsafe) above which SE edits")
    parser.add_argument("--selection", default="", help="how it was chosen (recorded)")
    args = parser.parse_args(argv)
    policy = ShieldPolicy.load(args.snapshot)  # refuses an unusable snapshot
    tensors, metadata = load_checkpoint(args.snapshot)
    # Re-shipping a shipped model (e.g. at another gate threshold) keeps the snapshot its
    # weights came from.
    metadata.setdefault("shipped_from", str(args.snapshot))
    if args.selection:
        metadata["selection"] = args.selection
    if args.gate_threshold is not None:
        if policy.gate is None:
            raise SystemExit(f"{args.snapshot} has no gate: --gate-threshold does not apply")
        metadata["gate_threshold"] = args.gate_threshold
    save_checkpoint(args.out, tensors, metadata)
    ShieldPolicy.load(args.out)
    print(f"{args.out} <- {args.snapshot} ({metadata['steps']} steps"
          + (f", gate threshold {args.gate_threshold}" if args.gate_threshold else "") + ")")


def sweep_main(argv: list[str] | None = None) -> None:
    from seditor_ros.training.sweep import RESULTS_JSON, SweepSpec, markdown_table, run_sweep

    parser = argparse.ArgumentParser(
        prog="seditor-sweep",
        description="Train a grid (tasks x algorithms x seeds x --grid-set values) on Ray, one "
        "seditor-train run per trial under --sweep-dir, and gather one table (results.json, "
        "results.md). Run it again to resume: finished trials are skipped, the others "
        "continue from their checkpoints (seditor_ros/training/sweep.py explains). Exits 1 "
        "unless every trial has finished.",
    )
    parser.add_argument("--sweep-dir", type=Path, required=True,
                        help="where the trials' run directories, logs and the table go")
    parser.add_argument("--tasks", nargs="+", default=["PointGoal1"], metavar="TASK",
                        help="tasks, e.g. PointGoal1 CarGoal1")
    parser.add_argument("--algos", nargs="+", default=["seditor"], choices=ALGORITHMS,
                        metavar="ALGO", help=f"algorithms: {', '.join(ALGORITHMS)}")
    parser.add_argument("--seeds", nargs="+", type=int, default=[0], metavar="SEED",
                        help="seeds")
    parser.add_argument("--env-steps", type=int, default=1_000_000,
                        help="train every trial until this many env steps")
    parser.add_argument("--preset", default="dropin", choices=PRESETS,
                        help="hyperparameter preset of new trials (see seditor-train --help)")
    parser.add_argument("--set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override one TrainConfig field in every new trial")
    parser.add_argument("--grid-set", action="append", default=[], metavar="FIELD=V1,V2",
                        help="one trial per value (and per combination with other --grid-set)")
    parser.add_argument("--address",
                        help="an existing Ray cluster (e.g. auto or HOST:6379); default: a "
                             "private local Ray instance")
    parser.add_argument("--num-cpus", type=int,
                        help="local Ray's CPUs, one trial each (default: this machine's cores)")
    parser.add_argument("--max-concurrent", type=int, help="at most this many trials at once")
    parser.add_argument("--nice", type=int, default=10,
                        help="the trainers' niceness (Ray's workers run at 15 or more: "
                             "going below takes root)")
    args = parser.parse_args(argv)

    grid = {}
    for pair in args.grid_set:
        name, _, values = pair.partition("=")
        grid[name] = tuple(value for value in values.split(",") if value)
        if not grid[name]:
            parser.error(f"--grid-set {pair}: no values")
    for option, value in (("--num-cpus", args.num_cpus), ("--max-concurrent", args.max_concurrent)):
        if value is not None and value < 1:
            parser.error(f"{option} must be at least 1")
    if common := grid.keys() & {pair.partition("=")[0] for pair in args.set}:
        parser.error(f"{', '.join(common)}: in both --set and --grid-set")
    try:
        tasks = tuple(dict.fromkeys(contract.parse_task(task).name for task in args.tasks))
        spec = SweepSpec(args.sweep_dir.resolve(), tasks, tuple(dict.fromkeys(args.algos)),
                         tuple(dict.fromkeys(args.seeds)), args.env_steps, args.preset,
                         tuple(args.set), grid)
        # Fail before Ray starts, not in a trial's log: every trial's config must be valid.
        for trial in spec.trials():
            make_config(args.preset, trial.algorithm,
                        **_parse_overrides(spec.trial_overrides(trial)))
    except ValueError as error:
        parser.error(str(error))
    rows = run_sweep(spec, args.address, args.num_cpus, args.max_concurrent, args.nice)
    print(markdown_table(spec, rows), end="")
    print(spec.sweep_dir / RESULTS_JSON)
    if any(row["status"] != "finished" for row in rows):
        raise SystemExit(1)
