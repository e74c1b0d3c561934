"""Results as data: every reported row is one JSON file in the repository, written by
`seditor-eval --record results/<model-or-study>/<row>.json`. The documents' tables are
generated from these files (`seditor-report`), never typed.

A row holds what `seditor-eval --json` prints (the summary, with the unshielded run on the
same layouts), the command that measured it, the checkpoint's SHA-256 (a row describes one
file: a replaced model needs its rows measured again) and every episode, column by column,
so a test can re-run a row's first episodes and compare them one by one.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import math
import re
import shlex
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from seditor_ros.assessment.metrics import Episode
from seditor_ros.policy.checkpoint import write_atomically
from seditor_ros.seeds import REGISTRY

_FLAT_LIST = re.compile(r"\[\s+([^\[\]{}]*?)\s+\]")
"""A JSON list of plain values over several lines: written on one (an episode column)."""
RESULTS_DIR = REGISTRY.parent
"""results/ of the checkout: the rows and the held-out block registry."""
REPOSITORY = RESULTS_DIR.parent
"""The checkout: rows and documents name files relative to it."""


@dataclass(frozen=True)
class ResultRow:
    """One measured row: a proposer behind a shield (and alone) on a set of layouts."""

    command: str
    """The seditor-eval command that measured it (paths relative to the checkout)."""
    checkpoint: str
    """The checkpoint evaluated, relative to the checkout (e.g. models/PointGoal1.safetensors)."""
    checkpoint_sha256: str
    recorded: str
    """When it was measured (ISO 8601 with the UTC offset)."""
    summary: dict[str, Any]
    """What seditor-eval --json prints: the shielded summary, `unshielded` inside it."""
    episodes: dict[str, list]
    """The shielded run's episodes, column by column (Episode's fields)."""
    unshielded_episodes: dict[str, list] | None = None
    """The proposer alone on the same layouts, likewise; None where no baseline ran."""

    @property
    def episode_records(self) -> list[Episode]:
        return episodes_from_columns(self.episodes)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)


def file_sha256(path: str | Path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def relative_to_checkout(path: str | Path) -> str:
    """An absolute path inside the checkout relative to it; anything else as given (so a
    recorded command names no machine's directories)."""
    if not Path(path).is_absolute() or not Path(path).resolve().is_relative_to(REPOSITORY):
        return str(path)
    return str(Path(path).resolve().relative_to(REPOSITORY))


def episode_columns(episodes: list[Episode]) -> dict[str, list]:
    """Episodes as one list per Episode field, in evaluation order (Episode.index)."""
    ordered = sorted(episodes, key=lambda episode: episode.index)
    return {field.name: [getattr(episode, field.name) for episode in ordered]
            for field in dataclasses.fields(Episode)}


def episodes_from_columns(columns: dict[str, list]) -> list[Episode]:
    names = [field.name for field in dataclasses.fields(Episode)]
    return [Episode(**dict(zip(names, values, strict=True)))
            for values in zip(*(columns[name] for name in names), strict=True)]


def make_row(
    command: str,
    checkpoint: str | Path,
    summary: dict[str, Any],
    episodes: list[Episode],
    unshielded_episodes: list[Episode] | None,
) -> ResultRow:
    checkpoint_name = relative_to_checkout(Path(checkpoint).resolve())
    return ResultRow(
        command=command,
        checkpoint=checkpoint_name,
        checkpoint_sha256=file_sha256(checkpoint),
        recorded=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        summary={**summary, "checkpoint": checkpoint_name},
        episodes=episode_columns(episodes),
        unshielded_episodes=(None if unshielded_episodes is None
                             else episode_columns(unshielded_episodes)),
    )


def save_row(path: str | Path, row: ResultRow) -> None:
    """Write a row atomically (checkpoint.write_atomically)."""
    text = _FLAT_LIST.sub(lambda flat: "[" + " ".join(flat[1].split()) + "]",
                          json.dumps(_json_safe(row.to_dict()), indent=1)) + "\n"
    write_atomically(Path(path), text.encode())


def load_row(path: str | Path) -> ResultRow:
    """A row file; ValueError naming the file if it is not one."""
    try:
        recorded = json.loads(Path(path).read_text())
        return ResultRow(**recorded)
    except (json.JSONDecodeError, TypeError) as error:
        raise ValueError(f"{path}: not a result row ({error})") from None


def rerun(row: ResultRow, episodes: int) -> list[Episode]:
    """The row's shielded run again, on its first `episodes` episodes (at least
    EVALUATION_ENVS, so on as many envs as the row's own run)."""
    from seditor_ros.assessment.actors import shield_actor
    from seditor_ros.assessment.episodes import EVALUATION_ENVS, run_episodes
    from seditor_ros.assessment.lidar_noise import LidarNoise
    from seditor_ros.policy.inference import ShieldPolicy
    from seditor_ros.rule_shield import rule_parameters_from_dict
    from seditor_ros.rule_shield.backstop import BackstopParameters

    if episodes < min(EVALUATION_ENVS, row.summary["episodes"]):
        raise ValueError(f"re-run at least {EVALUATION_ENVS} episodes (as many envs as the row)")
    summary = row.summary
    policy = ShieldPolicy.load(REPOSITORY / row.checkpoint)
    if summary["gate_threshold"] is not None:
        policy.gate_threshold = summary["gate_threshold"]
    rule = summary.get("rule_parameters")
    backstop = summary.get("backstop_parameters")
    noise = summary.get("shield_lidar_noise")
    actor = shield_actor(policy, summary["proposals"], summary["shield"], summary["seed"],
                         None if rule is None else rule_parameters_from_dict(rule),
                         summary["task"],
                         None if backstop is None else BackstopParameters(**backstop),
                         None if noise is None else LidarNoise(**noise))
    return run_episodes(actor, summary["task"], episodes, summary["seed"])


def _json_safe(value: Any) -> Any:
    """NaN (an undefined share, e.g. of zero clear steps) as null: strict JSON."""
    if isinstance(value, float) and math.isnan(value):
        return None
    if isinstance(value, dict):
        return {key: _json_safe(item) for key, item in value.items()}
    if isinstance(value, list | tuple):
        return [_json_safe(item) for item in value]
    return value


@dataclass(frozen=True)
class BenchTable:
    """A bench script's figures as the table the documents show (seditor-report `bench`):
    cells are formatted by the script, which owns their units."""

    command: str
    recorded: str
    caption: str
    columns: list[str]
    rows: list[list[str]]


def save_bench_table(path: str | Path, script: str, arguments: list[str], caption: str,
                     columns: list[str], rows: list[list[str]]) -> None:
    """Write a bench script's table (`script` run with `arguments`) atomically."""
    if any(len(row) != len(columns) for row in rows):
        raise ValueError("every row needs one cell per column")
    table = BenchTable(
        command=shlex.join([".venv/bin/python", relative_to_checkout(script),
                            *map(relative_to_checkout, arguments)]),
        recorded=time.strftime("%Y-%m-%d"), caption=caption, columns=columns, rows=rows)
    write_atomically(Path(path), (json.dumps(dataclasses.asdict(table), indent=1)
                                  + "\n").encode())


def load_bench_table(path: str | Path) -> BenchTable:
    try:
        return BenchTable(**json.loads(Path(path).read_text()))
    except (json.JSONDecodeError, TypeError) as error:
        raise ValueError(f"{path}: not a bench table ({error})") from None
