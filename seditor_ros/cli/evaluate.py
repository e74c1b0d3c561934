"""seditor-eval: measure a checkpoint behind a proposal source and a shield."""

from __future__ import annotations

import argparse
import dataclasses
import json
import shlex
import sys
from pathlib import Path

import torch

from seditor_ros import contract
from seditor_ros.assessment.actors import (
    NEEDS_NO_EDITOR,
    PROPOSAL_SOURCES,
    RULE_SHIELDS,
    SHIELDS,
    Actor,
    shield_actor,
)
from seditor_ros.assessment.episodes import run_episodes
from seditor_ros.assessment.lidar_noise import LidarNoise
from seditor_ros.assessment.metrics import (
    CLEAR_DISTANCE,
    EDIT_THRESHOLD,
    SWU_DEFINITION,
    Episode,
    compare_to_unshielded,
    summarize,
)
from seditor_ros.assessment.results import make_row, relative_to_checkout, save_row
from seditor_ros.assessment.video import record_episode, save_animation, side_by_side
from seditor_ros.cli.overrides import gate_threshold, parse_overrides
from seditor_ros.policy.inference import ShieldPolicy
from seditor_ros.rule_shield import load_parameters
from seditor_ros.rule_shield.backstop import BackstopParameters, default_backstop_parameters
from seditor_ros.seeds import (
    HELD_OUT_SEED,
    SCREENING_SEED,
    block_seed,
    block_uses,
    claim_fresh_block,
    held_out_block,
)

VIDEO_EVERY = 2
"""seditor-eval --video keeps every 2nd step (the GIF still plays in real time)."""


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
        f"{SCREENING_SEED} (seditor_ros.seeds).",
    )
    parser.add_argument("--checkpoint", type=Path, required=True, help="policy .safetensors")
    parser.add_argument("--task", help="task (default: the checkpoint's); layout must match")
    parser.add_argument("--episodes", type=int, default=20, help="number of episodes")
    parser.add_argument("--seed", type=int, default=SCREENING_SEED,
                        help="seed of the first episode layouts (default: the screening ones, "
                             "free to look at; a report claims held-out ones: --fresh-block)")
    parser.add_argument("--fresh-block", metavar="REPORT",
                        help="evaluate on REPORT's held-out block (instead of --seed): the "
                             "block it claimed before, else the first block no report has "
                             "used, recorded in results/held_out_blocks.json as used by REPORT")
    parser.add_argument("--video", type=Path,
                        help="write the first episode, shielded and unshielded side by side, "
                             "as a GIF (or an MP4 if PATH ends in .mp4): proposal and "
                             "executed arrows, lidar hits, edits")
    parser.add_argument("--video-steps", type=int, help="cap the animated episode's steps")
    parser.add_argument("--json", action="store_true", help="print the results as JSON")
    parser.add_argument("--record", type=Path, metavar="ROW.json",
                        help="also write the row as data (assessment.results: the summary, the "
                             "command, the checkpoint's hash, every episode), e.g. "
                             "results/PointGoal1/planner-learned.json; seditor-report makes "
                             "the documents' tables from such files")
    parser.add_argument("--reference-success", type=float,
                        help="success rate of unconstrained SAC at the same budget (for SWU)")
    parser.add_argument("--proposals", choices=PROPOSAL_SOURCES, default="policy",
                        help="proposal source: the checkpoint's own policy (UM), the scripted "
                             "goal-seeking planner (Safety Gym: ignores obstacles; a robot "
                             "profile's world: a Nav2-like local planner that avoids them, "
                             "imperfectly), the naive goal follower (profile worlds), a "
                             "teleop-like random walk, or a constant arc per episode (never "
                             "seeks the goal)")
    parser.add_argument("--shield", choices=SHIELDS, default="learned",
                        help="what edits the proposals: the checkpoint's editor, the rule-based "
                             "shield (collision_monitor style, seditor_ros.rule_shield), the "
                             "escape-aware backstop alone (rule_shield.backstop), the editor "
                             "then the rule shield (chained: two nodes in series), the editor "
                             "then the backstop (hybrid: one step), or none (the unshielded "
                             "baseline)")
    parser.add_argument("--rule-config", type=Path,
                        help="a params file (rule_shield: ros__parameters: ...) overriding "
                             "the rule shield's defaults")
    parser.add_argument("--rule-set", action="append", default=[], metavar="FIELD=VALUE",
                        help="override one rule shield parameter, e.g. "
                             "--rule-set time_before_collision=2.0")
    parser.add_argument("--backstop-set", action="append", default=[],
                        metavar="FIELD=VALUE",
                        help="backstop, hybrid: override one backstop parameter "
                             "(config/backstop.yaml), e.g. --backstop-set hazard_margin=0.1")
    parser.add_argument("--shield-lidar-noise", action="store_true",
                        help="the shield reads a noisy lidar (assessment.lidar_noise: range "
                             "noise 2 cm + 1 %% of the range, 5 %% of rays return nothing), "
                             "the proposer the clean one; measure with it, never train on it")
    parser.add_argument("--no-baseline", action="store_true",
                        help="with a shield, skip the unshielded run (no ratios)")
    parser.add_argument("--gate-threshold", type=gate_threshold,
                        help="drop-in editors: P(unsafe) above which the gate lets SE edit "
                             "(default: the checkpoint's)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    layout = contract.layout_for_task(args.task) if args.task else None
    policy = ShieldPolicy.load(args.checkpoint, layout=layout)
    if args.gate_threshold is not None:
        policy.gate_threshold = args.gate_threshold
    task = args.task or policy.metadata.task
    if args.fresh_block:
        args.seed = claim_fresh_block(args.fresh_block).seed
    block = held_out_block(args.seed)
    earlier = [use.report for use in block_uses() if use.block == block]
    if block is not None and earlier and not args.fresh_block:
        print(f"note: held-out block {block} (seed {block_seed(block)}) was reported before "
              f"({'; '.join(earlier)}): these numbers are not fresh; --fresh-block REPORT "
              "claims an unused block", file=sys.stderr)
    if isinstance(policy.layout, contract.ProfileFrameLayout) and args.video:
        parser.error("the robot-profile worlds do not render yet: drop --video")
    shield = args.shield if policy.has_editor or args.shield in NEEDS_NO_EDITOR else "none"
    rule_parameters = None
    if shield in RULE_SHIELDS:
        rule_parameters = load_parameters(policy.layout.robot, args.rule_config)
        rule_parameters = dataclasses.replace(
            rule_parameters, **parse_overrides(args.rule_set, type(rule_parameters))
        )

    shield_noise = LidarNoise() if args.shield_lidar_noise else None
    backstop_parameters = None
    if shield in ("backstop", "hybrid"):
        backstop_parameters = dataclasses.replace(
            default_backstop_parameters(policy.layout.robot),
            **parse_overrides(args.backstop_set, BackstopParameters))

    def actor(shield: str) -> Actor:
        return shield_actor(policy, args.proposals, shield, args.seed, rule_parameters, task,
                            backstop_parameters, shield_noise)

    def evaluate(shield: str) -> tuple[dict, list[Episode]]:
        episodes = run_episodes(actor(shield), task, args.episodes, args.seed)
        return summarize(episodes, args.reference_success,
                         policy.metadata.violation_target), episodes

    summary, episodes = evaluate(shield)
    unshielded_episodes = None
    summary.update(checkpoint=str(args.checkpoint), task=task,
                   algorithm=policy.metadata.algorithm, steps_trained=policy.metadata.steps,
                   editor_inputs=policy.editor_inputs, seed=args.seed, proposals=args.proposals,
                   shield=shield, gate_threshold=policy.gate_threshold if policy.gate else None,
                   held_out_block=block)
    if rule_parameters is not None:
        summary["rule_parameters"] = dataclasses.asdict(rule_parameters)
    if backstop_parameters is not None:
        summary["backstop_parameters"] = dataclasses.asdict(backstop_parameters)
    if shield_noise is not None:
        summary["shield_lidar_noise"] = dataclasses.asdict(shield_noise)
    if shield != "none" and not args.no_baseline:
        summary["unshielded"], unshielded_episodes = evaluate("none")
        summary.update(compare_to_unshielded(summary, summary["unshielded"]))
    if args.video:
        # The evaluation's first episode (env 0 starts from --seed), with and without shield.
        traces = [record_episode(task, actor(name), args.seed, args.video_steps)
                  for name in dict.fromkeys((shield, "none"))]
        titles = [f"{args.proposals} -> {shield} shield", f"{args.proposals} alone"]
        save_animation(side_by_side(traces, titles[: len(traces)]), args.video,
                       fps=1.0 / policy.layout.control_dt, every=VIDEO_EVERY)
        summary["video"] = str(args.video)
    if args.record:
        command = shlex.join(["seditor-eval", *map(relative_to_checkout, argv or sys.argv[1:])])
        save_row(args.record, make_row(command, args.checkpoint, summary, episodes,
                                       unshielded_episodes))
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
