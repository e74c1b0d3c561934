"""The training loop shared by every algorithm: collect, update, log, evaluate, checkpoint.

Run directory:
    policy.safetensors         the shipped policy checkpoint (what the nodes load)
    trainer_state.safetensors  everything `--resume` needs (never pickled)
    snapshots/                 policy-<env steps>.safetensors at every periodic evaluation
    metrics.csv                one row per log interval (and per evaluation)
    tensorboard/               the same scalars plus the algorithm's losses

Resume and the replay buffer: the buffer (up to 1.6 M frames, GBs) is not saved. After a
resume it starts empty and is refilled with `initial_random_steps` env steps of the
restored (stochastic) policy before updates continue; those steps count as env steps.
"""

from __future__ import annotations

import collections
import csv
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import torch
from torch.utils.tensorboard import SummaryWriter
from tqdm import tqdm

from seditor_ros import contract
from seditor_ros.assessment.episodes import run_episodes
from seditor_ros.assessment.metrics import summarize
from seditor_ros.envs import EnvPool
from seditor_ros.policy.checkpoint import (
    CheckpointError,
    load_checkpoint,
    load_modules,
    policy_metadata,
    save_checkpoint,
)
from seditor_ros.runs import METRICS_FILE, POLICY_FILE, SNAPSHOT_DIR, STATE_FILE
from seditor_ros.seeds import periodic_evaluation_seed, training_seed
from seditor_ros.training.algorithms import Algorithm, make_algorithm
from seditor_ros.training.algorithms.common import CONSTRAINT
from seditor_ros.training.config import TrainConfig
from seditor_ros.training.feeds import ReplayFeed, RolloutFeed
from seditor_ros.training.normalizer import RewardNormalizer
from seditor_ros.training.state import load_state, save_state

METRICS_COLUMNS = (
    "env_steps", "updates", "wall_time_s", "steps_per_s", "train_episodes",
    "train_success_rate", "train_violation_rate", "train_return", "lambda",
    "eval_success_rate", "eval_violation_rate", "eval_return",
)
RECENT_EPISODES = 100
"""Training-episode window of the live success rate."""


@dataclass
class Counters:
    env_steps: int = 0
    updates: int = 0
    episodes: int = 0
    wall_time_s: float = 0.0
    last_log: int = 0
    last_eval: int = 0
    last_checkpoint: int = 0
    resumes: int = 0
    refill_until: int = 0
    """Env steps below which no update runs (the initial random phase, or a refill)."""
    critics_only_until: int = 0
    """Env steps below which updates train only the critics (a critic warm-up after
    starting from a policy checkpoint, Trainer.from_policy)."""


FORK_FIXED_FIELDS = ("editor_inputs", "edit_gate", "foreign_bootstrap")
"""TrainConfig fields that decide the networks' inputs: a fork (Trainer.fork) keeps them."""


def refuse_fixed_fields(source: str | Path, overrides: dict[str, Any]) -> None:
    """ValueError if `overrides` change a field that shapes the networks (FORK_FIXED_FIELDS):
    the weights of `source` would not fit."""
    fixed = sorted(set(overrides) & set(FORK_FIXED_FIELDS))
    if fixed:
        raise ValueError(f"a run from {source} keeps its networks: cannot change "
                         f"{', '.join(fixed)}")


@dataclass
class RecentStats:
    """Training-rollout statistics for the progress bar and metrics.csv."""

    successes: collections.deque = field(
        default_factory=lambda: collections.deque(maxlen=RECENT_EPISODES)
    )
    returns: collections.deque = field(
        default_factory=lambda: collections.deque(maxlen=RECENT_EPISODES)
    )
    window_steps: int = 0
    window_violations: float = 0.0

    def violation_rate(self) -> float:
        return self.window_violations / self.window_steps if self.window_steps else math.nan


def native_bfloat16() -> bool:
    """Whether this CPU multiplies bfloat16 in hardware (AMX or AVX-512 BF16). Without it
    torch emulates bfloat16 matmuls: 49 ms against 0.7 ms for float32 (256 x 512 x 256, an
    AVX2-only AMD EPYC)."""
    try:
        flags = Path("/proc/cpuinfo").read_text()
    except OSError:
        return False
    return "amx_bf16" in flags or "avx512_bf16" in flags


class Trainer:
    def __init__(
        self,
        task: str,
        algorithm_name: str,
        config: TrainConfig,
        seed: int,
        run_dir: str | Path,
        command: str = "",
    ) -> None:
        self.task = contract.parse_any_task(task).name
        self.algorithm_name = algorithm_name
        self.config = config
        self.seed = seed
        self.run_dir = Path(run_dir)
        self.command = command
        self.layout = contract.layout_for_task(self.task)
        torch.set_num_threads(config.torch_threads)  # process-wide; 1 is fastest on 2 cores
        self.bfloat16 = config.bfloat16 and native_bfloat16()
        if config.bfloat16 and not self.bfloat16:
            print("bfloat16: this CPU has no native bfloat16 matmuls (no amx_bf16 or "
                  "avx512_bf16 flag), where they run ~70x slower than float32: updates run "
                  "in float32", file=sys.stderr)
        torch.manual_seed(seed)
        self.rng = np.random.default_rng(seed)
        self.algorithm: Algorithm = make_algorithm(algorithm_name, self.layout, config, seed)
        self.normalizer = RewardNormalizer(2, clip=config.reward_clip)
        self.counters = Counters(refill_until=config.initial_random_steps)
        self.stats = RecentStats()
        self.running_returns = np.zeros(config.num_envs)
        """Undiscounted return of each env's current training episode."""
        self.last_evaluation: dict[str, Any] = {}
        self.forked_from: dict[str, Any] | None = None
        """Where a fork (Trainer.fork) began: the source run, its env steps and the changed
        fields (training_config alone would claim the new values for the whole run)."""
        self.observations: np.ndarray | None = None
        """Stacked observations the training envs act on next."""
        self.episode_start = np.ones(config.num_envs, dtype=bool)
        """Rows of `observations` that begin an episode."""
        self.feed: ReplayFeed | RolloutFeed = (
            RolloutFeed(self.normalized) if self.algorithm.on_policy
            else ReplayFeed(config, self.layout, self.rng, self.normalized)
        )
        """What the updates train on, chosen once: sampled sequences or this rollout."""

    # ------------------------------------------------------------------ checkpoints

    def state(self) -> dict[str, Any]:
        return {
            "task": self.task, "algorithm_name": self.algorithm_name, "seed": self.seed,
            "config": self.config.to_dict(), "algorithm": self.algorithm.state_dict(),
            "normalizer": self.normalizer.state_dict(), "counters": vars(self.counters),
            "last_evaluation": self.last_evaluation, "forked_from": self.forked_from,
            "recent": {"successes": list(self.stats.successes),
                       "returns": list(self.stats.returns)},
            "rng": {"torch": torch.get_rng_state(), "numpy": self.rng.bit_generator.state},
        }

    def save_policy(self, path: Path) -> None:
        """The policy checkpoint (the shipped format), written atomically."""
        save_checkpoint(
            path,
            self.algorithm.policy_tensors(),
            policy_metadata(
                self.algorithm_name, self.task, self.seed, self.counters.env_steps,
                evaluation=self.last_evaluation, command=self.command,
                editor_inputs=self.config.editor_inputs, edit_gate=self.config.edit_gate,
                training_config=self.config.to_dict(), forked_from=self.forked_from or None,
            ),
        )

    def save(self) -> None:
        """Policy checkpoint, then full trainer state; each written atomically."""
        self.counters.last_checkpoint = self.counters.env_steps
        self.save_policy(self.run_dir / POLICY_FILE)
        save_state(self.run_dir / STATE_FILE, self.state())

    @classmethod
    def resume(cls, run_dir: str | Path, command: str = "") -> Trainer:
        """Rebuild a trainer from run_dir/trainer_state.safetensors (see module docstring)."""
        return cls._restore(load_state(Path(run_dir) / STATE_FILE), run_dir, command)

    @classmethod
    def fork(
        cls, source_dir: str | Path, run_dir: str | Path, command: str = "", **overrides: Any
    ) -> Trainer:
        """A new run in run_dir that continues source_dir's last checkpoint (networks,
        optimisers, λ, normaliser, env-step count) with `overrides` on its config: fine-tuning
        with a changed recipe. source_dir is only read. Fields that shape the networks
        (FORK_FIXED_FIELDS) cannot change: the saved weights would not fit."""
        refuse_fixed_fields(source_dir, overrides)
        source_state = Path(source_dir) / STATE_FILE
        if not source_state.exists():
            raise ValueError(f"no {STATE_FILE} in {source_dir}")
        state = load_state(source_state)
        state["config"] = TrainConfig.from_dict(state["config"]).updated(overrides).to_dict()
        state["forked_from"] = {
            "run_dir": str(source_dir), "env_steps": state["counters"]["env_steps"],
            "changed": overrides, "source_forked_from": state.get("forked_from"),
        }
        return cls._restore(state, run_dir, command)

    @classmethod
    def from_policy(
        cls, checkpoint: str | Path, run_dir: str | Path, command: str = "", **overrides: Any
    ) -> Trainer:
        """A new run in run_dir that starts from a policy checkpoint's networks (a shipped
        model: UM, SE and the gate), with `overrides` on the config it was trained with:
        fine-tuning where the source run directory is gone. The checkpoint holds no
        critics, optimisers, λ, temperatures or normaliser, so those start fresh: set
        `initial_lambda` near the source run's λ and `initial_alpha` low (a high temperature
        randomises trained actors soon after the warm-up). The env-step count continues from
        the checkpoint's, and for `critic_warmup_steps` only the critics learn. Fresh critics
        that have seen only a safe editor's rollouts can mislead it: measure the result on
        screening seeds before trusting it (docs/journal/ has what was tried)."""
        tensors, metadata = load_checkpoint(checkpoint)
        if metadata.training_config is None:
            raise CheckpointError(f"{checkpoint}: metadata lacks training_config")
        if not metadata.algorithm.startswith("seditor"):
            raise ValueError(f"{checkpoint}: starting from a policy checkpoint needs a seditor "
                             f"checkpoint (critic warm-up), not {metadata.algorithm!r}")
        refuse_fixed_fields(checkpoint, overrides)
        config = TrainConfig.from_dict(metadata.training_config).updated(overrides)
        trainer = cls(metadata.task, metadata.algorithm, config, metadata.seed, run_dir, command)
        load_modules(checkpoint, tensors, trainer.algorithm.policy_modules())
        steps = metadata.steps
        trainer.counters = Counters(
            env_steps=steps, last_log=steps, last_eval=steps, last_checkpoint=steps,
            # No random phase: the loaded (stochastic) policy fills the empty replay.
            refill_until=steps + config.initial_random_steps,
            critics_only_until=steps + config.critic_warmup_steps,
        )
        trainer.forked_from = {
            "checkpoint": str(checkpoint), "env_steps": steps, "changed": overrides,
            "source_forked_from": metadata.forked_from,
        }
        return trainer

    @classmethod
    def _restore(cls, state: dict[str, Any], run_dir: str | Path, command: str) -> Trainer:
        config = TrainConfig.from_dict(state["config"])
        trainer = cls(state["task"], state["algorithm_name"], config, state["seed"], run_dir,
                      command)
        trainer.algorithm.load_state_dict(state["algorithm"])
        trainer.normalizer.load_state_dict(state["normalizer"])
        trainer.counters = Counters(**state["counters"])
        trainer.counters.resumes += 1
        trainer.counters.refill_until = (
            trainer.counters.env_steps + trainer.config.initial_random_steps
        )
        trainer.last_evaluation = state["last_evaluation"]
        trainer.forked_from = state.get("forked_from")  # absent in states written before forks
        trainer.stats.successes.extend(state["recent"]["successes"])
        trainer.stats.returns.extend(state["recent"]["returns"])
        torch.set_rng_state(state["rng"]["torch"])
        trainer.rng.bit_generator.state = state["rng"]["numpy"]
        trainer._truncate_metrics(trainer.counters.env_steps)
        return trainer

    def _truncate_metrics(self, env_steps: int) -> None:
        """Drop rows written after the checkpoint we resume from (a kill -9 leaves them)."""
        path = self.run_dir / METRICS_FILE
        if not path.exists():
            return
        with path.open(newline="") as file:
            rows = [row for row in csv.DictReader(file) if int(row["env_steps"]) <= env_steps]
        with path.open("w", newline="") as file:
            writer = csv.DictWriter(file, METRICS_COLUMNS)
            writer.writeheader()
            writer.writerows(rows)

    # ------------------------------------------------------------------ logging

    def _write_metrics(self, row: dict[str, Any], writer: SummaryWriter) -> None:
        """Append the fixed metrics.csv columns; every number (losses too) to TensorBoard."""
        path = self.run_dir / METRICS_FILE
        new_file = not path.exists()
        with path.open("a", newline="") as file:
            csv_writer = csv.DictWriter(file, METRICS_COLUMNS)
            if new_file:
                csv_writer.writeheader()
            csv_writer.writerow({key: row.get(key, "") for key in METRICS_COLUMNS})
        for key, value in row.items():
            if key != "env_steps" and math.isfinite(value):
                writer.add_scalar(key if "/" in key else f"train/{key}", value, row["env_steps"])

    def evaluate(self) -> dict[str, Any]:
        def act(observations: np.ndarray, episode_start: np.ndarray) -> tuple[np.ndarray, ...]:
            proposed = executed = self.algorithm.act(
                torch.from_numpy(observations), deterministic=True
            ).numpy()
            return executed, proposed

        # Fixed evaluation seeds, distinct from training's, so evaluations are comparable.
        episodes = run_episodes(act, self.task, self.config.eval_episodes,
                                seed=periodic_evaluation_seed(self.seed))
        self.last_evaluation = {
            "env_steps": self.counters.env_steps,
            **summarize(episodes, violation_target=self.config.violation_target),
        }
        self.counters.last_eval = self.counters.env_steps
        # Safe-RL runs are not monotone (λ can overshoot into a robot that stands still):
        # keep every evaluated policy so the best one can be chosen and re-evaluated.
        snapshot = f"policy-{self.counters.env_steps:09d}.safetensors"
        self.save_policy(self.run_dir / SNAPSHOT_DIR / snapshot)
        return self.last_evaluation

    # ------------------------------------------------------------------ the loop

    def train(self, total_env_steps: int, progress: bool = True) -> None:
        config = self.config
        self.run_dir.mkdir(parents=True, exist_ok=True)
        writer = SummaryWriter(self.run_dir / "tensorboard", purge_step=self.counters.env_steps)
        pool = self.make_pool()
        bar = tqdm(total=total_env_steps, initial=self.counters.env_steps, disable=not progress,
                   unit="step", dynamic_ncols=True)
        started = time.perf_counter() - self.counters.wall_time_s
        self._steps_at_log, self._time_at_log = self.counters.env_steps, time.perf_counter()
        update_metrics: dict[str, float] = {}

        while self.counters.env_steps < total_env_steps:
            update_metrics = self.iteration(pool) or update_metrics
            bar.update(config.unroll_length * pool.num_envs)
            # Bookkeeping at interval boundaries (and a final evaluation).
            steps = self.counters.env_steps
            self.counters.wall_time_s = time.perf_counter() - started
            due_eval = (steps - self.counters.last_eval >= config.eval_interval
                        or steps >= total_env_steps)
            if steps - self.counters.last_log >= config.log_interval or due_eval:
                row = self._log(writer, due_eval, update_metrics)
                bar.set_postfix(success=f"{row['train_success_rate']:.2f}",
                                violation=f"{row['train_violation_rate']:.1e}",
                                lam=f"{row['lambda']:.3g}", sps=f"{row['steps_per_s']:.0f}")
            if steps - self.counters.last_checkpoint >= config.checkpoint_interval:
                self.save()
        self.save()
        bar.close()
        writer.close()

    def make_pool(self) -> EnvPool:
        """The training envs, reset; a resumed run starts fresh episodes from its own seeds."""
        pool = EnvPool(self.task, self.config.num_envs)
        self.observations = pool.reset(seed=training_seed(self.seed, self.counters.resumes))
        self.episode_start[:] = True
        return pool

    def iteration(self, pool: EnvPool) -> dict[str, float]:
        """One training iteration: `unroll_length` steps of every env, then (once past the
        random / refill phase) λ on this rollout and the gradient updates. Returns the
        update's metrics ({} when there was no update)."""
        config = self.config
        algorithm = self.algorithm
        random_phase = self.counters.env_steps < config.initial_random_steps
        rollout_costs = []
        self.feed.begin()
        for _ in range(config.unroll_length):
            observations = self.observations
            if random_phase:
                actions = self.rng.uniform(-1.0, 1.0, (pool.num_envs, 2)).astype(np.float32)
                proposals = actions
            else:
                executed, proposed = algorithm.explore(
                    torch.from_numpy(observations), episode_start=self.episode_start
                )
                actions, proposals = executed.numpy(), proposed.numpy()
            step = pool.step(actions)
            rewards = np.stack([step.rewards, -step.costs], axis=-1)  # (r, r_c)
            self.normalizer.update(torch.from_numpy(rewards))
            self.feed.add(observations, actions, proposals, rewards, step)
            rollout_costs.append(step.costs)
            self._record_episodes(step)
            self.observations = step.observations
            self.episode_start = step.done
            self.counters.env_steps += pool.num_envs

        if self.counters.env_steps < self.counters.refill_until or not self.feed.ready():
            return {}
        algorithm.step_lagrangian(-torch.from_numpy(np.stack(rollout_costs)).reshape(-1))
        metrics: dict[str, float] = {}
        with torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.bfloat16):
            for batch in self.feed.batches():
                if self.counters.env_steps < self.counters.critics_only_until:
                    metrics = algorithm.update(batch, critics_only=True)
                else:
                    metrics = algorithm.update(batch)
                self.counters.updates += 1
        return metrics

    def normalized(self, rewards: torch.Tensor) -> torch.Tensor:
        """Rewards (..., 2) as the critics learn them: normalised, except r_c stays raw when
        config.normalize_constraint_reward is off."""
        normalized = self.normalizer.normalize(rewards)
        if not self.config.normalize_constraint_reward:
            normalized[..., CONSTRAINT] = rewards[..., CONSTRAINT]
        return normalized

    def _log(self, writer: SummaryWriter, with_evaluation: bool,
             update_metrics: dict[str, float]) -> dict[str, Any]:
        """One metrics.csv / TensorBoard row (training speed excludes evaluation time)."""
        now = time.perf_counter()
        steps = self.counters.env_steps
        speed = (steps - self._steps_at_log) / max(now - self._time_at_log, 1e-9)
        row = self._metrics_row(speed)
        if with_evaluation:
            evaluation = self.evaluate()
            row.update(eval_success_rate=evaluation["success_rate"],
                       eval_violation_rate=evaluation["violation_rate"],
                       eval_return=evaluation["return"])
        row.update(update_metrics)
        self._write_metrics(row, writer)
        self.counters.last_log = steps
        self._steps_at_log, self._time_at_log = steps, time.perf_counter()
        return row

    def _record_episodes(self, step: Any) -> None:
        self.stats.window_steps += len(step.costs)
        self.stats.window_violations += float(step.costs.sum())
        for i in np.flatnonzero(step.done):
            self.stats.successes.append(float(step.terminated[i]))
        self.running_returns += step.rewards
        for i in np.flatnonzero(step.done):
            self.stats.returns.append(float(self.running_returns[i]))
            self.running_returns[i] = 0.0
        self.counters.episodes += int(step.done.sum())

    def _metrics_row(self, steps_per_s: float) -> dict[str, Any]:
        stats = self.stats
        row = {
            "env_steps": self.counters.env_steps, "updates": self.counters.updates,
            "wall_time_s": round(self.counters.wall_time_s, 1), "steps_per_s": steps_per_s,
            "train_episodes": self.counters.episodes,
            "train_success_rate": float(np.mean(stats.successes)) if stats.successes else math.nan,
            "train_violation_rate": stats.violation_rate(),
            "train_return": float(np.mean(stats.returns)) if stats.returns else math.nan,
            "lambda": self.algorithm.lagrange_multiplier,
        }
        stats.window_steps, stats.window_violations = 0, 0.0
        return row
