"""seditor-train: train SEditor or a baseline on a task (no ROS)."""

from __future__ import annotations

import argparse
import shlex
import sys
from pathlib import Path

from seditor_ros.cli.overrides import parse_overrides
from seditor_ros.policy.checkpoint import CheckpointError
from seditor_ros.policy.networks import ALGORITHMS
from seditor_ros.runs import STATE_FILE
from seditor_ros.training.config import (
    CPU_DEVIATIONS,
    DROPIN_EXTENSION,
    PRESETS,
    describe_preset,
    make_config,
)
from seditor_ros.training.trainer import Trainer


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
            trainer = start(args.init_from, args.run_dir, command, **parse_overrides(args.set))
        except (ValueError, CheckpointError) as error:
            raise SystemExit(f"--init-from: {error}") from None
    else:
        config = make_config(args.preset, args.algo, **parse_overrides(args.set))
        trainer = Trainer(args.task, args.algo, config, args.seed, args.run_dir, command)
    trainer.train(args.env_steps, progress=not args.no_progress)
    evaluation = trainer.last_evaluation
    print(f"done: {trainer.counters.env_steps} env steps; eval success "
          f"{evaluation.get('success_rate', float('nan')):.2f}, violation rate "
          f"{evaluation.get('violation_rate', float('nan')):.2e}; {args.run_dir}")
