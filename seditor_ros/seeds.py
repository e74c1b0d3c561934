"""The seed spaces of one training seed: which layouts train, which evaluate, which decide.

Env i of a pool reset with seed S plays the layouts of generator S + i, so a space is a
range of generator seeds. For every `--seed` in [0, MAX_SEED) the four spaces are disjoint
from each other and from those of every other training seed: no run trains on the layouts
its snapshots are chosen on (screening) or reported on (held-out).
"""

from __future__ import annotations

import datetime
import json
import os
import tempfile
from dataclasses import asdict, dataclass
from pathlib import Path

MAX_SEED = 1000
"""Training seeds 0 .. 999."""
MAX_ENVS = 100
"""Envs (or evaluation episodes run in parallel) per pool."""
MAX_RESUMES = 100
"""Resumes of one run (each starts fresh training episodes from its own seeds)."""

HELD_OUT_SEED = 20_000
"""First seed of the held-out evaluation (what docs and model cards report)."""
HELD_OUT_GENERATORS = 10_000
"""Held-out generator seeds 20,000 .. 29,999 (screening starts at 30,000)."""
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
        "held_out": range(HELD_OUT_SEED, HELD_OUT_SEED + HELD_OUT_GENERATORS),
    }


def _check(seed: int) -> None:
    if not 0 <= seed < MAX_SEED:
        raise ValueError(f"training seeds are 0 .. {MAX_SEED - 1}, got {seed}")


# ---------------------------------------------------------------------------------------
# Held-out blocks: each reported once, and recorded as used

BLOCK_GENERATORS = 10
"""Generator seeds per held-out block: an evaluation with seed S runs its envs on
generators S .. S + 9 (assessment.episodes.EVALUATION_ENVS), however many episodes each
plays, so a block is those ten generators with every episode they can play."""
HELD_OUT_BLOCKS = HELD_OUT_GENERATORS // BLOCK_GENERATORS
REGISTRY = Path(__file__).resolve().parents[1] / "results" / "held_out_blocks.json"
"""Which held-out blocks reports have used (committed: results are data)."""


@dataclass(frozen=True)
class BlockUse:
    """One report's claim of a held-out block."""

    block: int
    """Block index: generators HELD_OUT_SEED + 10 * block .. + 9."""
    report: str
    """What the block's numbers were reported as (a results file, a card, a session)."""
    date: str
    """When it was claimed (YYYY-MM-DD)."""

    @property
    def seed(self) -> int:
        return block_seed(self.block)


def block_seed(block: int) -> int:
    """The `--seed` of held-out block `block`."""
    if not 0 <= block < HELD_OUT_BLOCKS:
        raise ValueError(f"held-out blocks are 0 .. {HELD_OUT_BLOCKS - 1}, got {block}")
    return HELD_OUT_SEED + BLOCK_GENERATORS * block


def held_out_block(seed: int) -> int | None:
    """The held-out block whose generators an evaluation with `seed` uses first (None:
    not a held-out seed)."""
    offset = seed - HELD_OUT_SEED
    return offset // BLOCK_GENERATORS if 0 <= offset < HELD_OUT_GENERATORS else None


def block_uses(path: Path | None = None) -> list[BlockUse]:
    """Every recorded use (in `path`, default REGISTRY), oldest first."""
    path = REGISTRY if path is None else path
    if not path.exists():
        return []
    return [BlockUse(**entry) for entry in json.loads(path.read_text())["uses"]]


def claim_fresh_block(report: str, path: Path | None = None) -> BlockUse:
    """The block `report` claimed before (every row of one report shares its layouts),
    else the lowest block no report has used, recorded as used by `report` (atomically,
    in `path`, default REGISTRY)."""
    path = REGISTRY if path is None else path
    uses = block_uses(path)
    if earlier := next((use for use in uses if use.report == report), None):
        return earlier
    used = {use.block for use in uses}
    fresh = next((block for block in range(HELD_OUT_BLOCKS) if block not in used), None)
    if fresh is None:
        raise ValueError(f"every one of the {HELD_OUT_BLOCKS} held-out blocks has been used")
    claim = BlockUse(fresh, report, datetime.date.today().isoformat())
    _write(path, [*uses, claim])
    return claim


def _write(path: Path, uses: list[BlockUse]) -> None:
    document = {
        "about": "Held-out blocks (seditor_ros.seeds): block k is --seed 20000 + 10 k. A block "
                 "is reported once; a report claims a fresh one (seditor-eval --fresh-block).",
        "uses": [asdict(use) for use in uses],
    }
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    with os.fdopen(descriptor, "w") as file:
        file.write(json.dumps(document, indent=2) + "\n")
    os.replace(temporary, path)
