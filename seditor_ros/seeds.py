"""The seed spaces of one training seed: which layouts train, which evaluate, which decide.

Env i of a pool reset with seed S plays the layouts of generator S + i, so a space is a
range of generator seeds. For every `--seed` in [0, MAX_SEED) the four spaces are disjoint
from each other and from those of every other training seed: no run trains on the layouts
its snapshots are chosen on (screening) or reported on (held-out).
"""

from __future__ import annotations

MAX_SEED = 1000
"""Training seeds 0 .. 999."""
MAX_ENVS = 100
"""Envs (or evaluation episodes run in parallel) per pool."""
MAX_RESUMES = 100
"""Resumes of one run (each starts fresh training episodes from its own seeds)."""

HELD_OUT_SEED = 20_000
"""First seed of the held-out evaluation (what docs and model cards report)."""
SCREENING_SEED = 30_000
"""First seed of screening (where recipes and snapshots are decided)."""
PERIODIC_EVALUATION_BASE = 100_000
"""Periodic evaluations of training seed s use seeds from 100,000 + s * MAX_ENVS."""
TRAINING_BASE = 1_000_000
"""Training envs of training seed s use seeds from 1,000,000 + s * MAX_RESUMES * MAX_ENVS."""


def training_seed(seed: int, resumes: int) -> int:
    """First env seed of the training pool after `resumes` resumes."""
    _check(seed)
    if not 0 <= resumes < MAX_RESUMES:
        raise ValueError(f"at most {MAX_RESUMES - 1} resumes, got {resumes}")
    return TRAINING_BASE + (seed * MAX_RESUMES + resumes) * MAX_ENVS


def periodic_evaluation_seed(seed: int) -> int:
    """First env seed of the trainer's periodic evaluations (the same layouts each time)."""
    _check(seed)
    return PERIODIC_EVALUATION_BASE + seed * MAX_ENVS


def seed_spaces(seed: int) -> dict[str, range]:
    """Every generator seed each space of training seed `seed` may use."""
    training = training_seed(seed, 0)
    evaluation = periodic_evaluation_seed(seed)
    return {
        "training": range(training, training + MAX_RESUMES * MAX_ENVS),
        "periodic_evaluation": range(evaluation, evaluation + MAX_ENVS),
        "screening": range(SCREENING_SEED, SCREENING_SEED + MAX_ENVS),
        "held_out": range(HELD_OUT_SEED, HELD_OUT_SEED + MAX_ENVS),
    }


def _check(seed: int) -> None:
    if not 0 <= seed < MAX_SEED:
        raise ValueError(f"training seeds are 0 .. {MAX_SEED - 1}, got {seed}")
