"""The documents' results tables, generated from the result rows (assessment.results).

A document marks each generated table with a comment naming its kind and the rows:

    <!-- seditor-report rows results/PointGoal1/block-2/*.json -->
    (generated: a caption and the table)
    <!-- /seditor-report -->

`rows`: one line per row file (a proposer behind a shield) and one per proposer alone, with
intervals and counts (a model card's table). `models`: one line per checkpoint, one cell
per proposer behind the editor and alone (the README's table). `bar`: one line per
checkpoint's own-UM row, against the bar (metrics.BAR_SUCCESS, BAR_VIOLATION_RATE).
`calibration`: the robot-profile worlds' calibration files (results/calibration/). `bench`:
bench scripts' tables (results/bench/). `backstop`: the backstop's tuning sweeps
(results/backstop_sweep/). Every row of a table must share its layouts (seed) and episode
count: a table compares like with like.
"""

from __future__ import annotations

import json
import math
import re
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

from seditor_ros import contract
from seditor_ros.assessment.actors import PROPOSAL_SOURCES, SHIELDS
from seditor_ros.assessment.clutter_episodes import load_calibration
from seditor_ros.assessment.metrics import (
    BAR_SUCCESS,
    BAR_VIOLATION_RATE,
    EDIT_THRESHOLD,
    meets_the_bar,
)
from seditor_ros.assessment.results import REPOSITORY, ResultRow, load_bench_table, load_row
from seditor_ros.seeds import BLOCK_GENERATORS, block_seed, held_out_block

MARKED_TABLE = re.compile(
    r"(?P<open><!-- seditor-report (?P<kind>\w+) (?P<rows>\S+) -->\n)"
    r"(?P<body>.*?)"
    r"(?P<close><!-- /seditor-report -->)",
    re.DOTALL,
)
DOCUMENT_GLOBS = ("README.md", "docs/*.md", "models/*.md")
"""The documents whose tables seditor-report writes (the journal's stay as they were)."""

PROPOSER_LABELS = {"policy": "own UM", "planner": "scripted planner",
                   "teleop": "teleop-like walk", "arc": "constant arc"}
SHIELD_LABELS = {"learned": "editor", "rule": "rule shield", "backstop": "backstop alone",
                 "chained": "editor + rule shield", "hybrid": "editor + backstop",
                 "none": "alone"}


@dataclass(frozen=True)
class StaleTable:
    document: Path
    rows: str
    """The marker's row pattern."""


def documents(root: Path = REPOSITORY) -> list[Path]:
    return sorted(path for pattern in DOCUMENT_GLOBS for path in root.glob(pattern))


def regenerate(text: str, root: Path = REPOSITORY) -> str:
    """The document with every marked table written from its rows."""
    def table(match: re.Match) -> str:
        kind = match["kind"]
        if kind in FILE_RENDERERS:
            paths = sorted(root.glob(match["rows"]))
            if not paths:
                raise ValueError(f"no files match {match['rows']}")
            return match["open"] + FILE_RENDERERS[kind](paths) + match["close"]
        body = RENDERERS.get(kind)
        if body is None:
            raise ValueError(f"unknown table kind {kind!r}; "
                             f"expected one of {', '.join([*RENDERERS, *FILE_RENDERERS])}")
        return match["open"] + body(load_rows(match["rows"], root)) + match["close"]

    return MARKED_TABLE.sub(table, text)


def stale_tables(root: Path = REPOSITORY) -> list[StaleTable]:
    """The marked tables that differ from what their rows give."""
    stale = []
    for document in documents(root):
        text = document.read_text()
        pairs = zip(MARKED_TABLE.finditer(text), MARKED_TABLE.finditer(regenerate(text, root)),
                    strict=True)
        stale += [StaleTable(document, old["rows"]) for old, new in pairs
                  if old.group(0) != new.group(0)]
    return stale


def load_rows(pattern: str, root: Path = REPOSITORY) -> list[ResultRow]:
    paths = sorted(root.glob(pattern))
    if not paths:
        raise ValueError(f"no result rows match {pattern}")
    rows = [load_row(path) for path in paths]
    layouts = {(row.summary["seed"], row.summary["episodes"]) for row in rows}
    if len(layouts) > 1:
        raise ValueError(f"{pattern}: rows on different layouts (seed, episodes) {sorted(layouts)}"
                         ": a table compares rows on the same layouts")
    return rows


def layouts_caption(rows: list[ResultRow]) -> str:
    seed, episodes = rows[0].summary["seed"], rows[0].summary["episodes"]
    block = held_out_block(seed)
    where = (f"held-out block {block} (generators {block_seed(block)}–"
             f"{block_seed(block) + BLOCK_GENERATORS - 1})" if block is not None
             else f"the layouts of seed {seed} (not held out)")
    return f"{episodes} episodes per row on {where}, the same layouts in every row"


def rows_table(rows: list[ResultRow]) -> str:
    """A proposer alone, then behind each shield, for each proposer: with 95 % intervals."""
    header = ("| proposer → shield | success (95 % CI) | violations / 1,000 steps (95 % CI) | "
              "violating steps | violating episodes | mean length (× alone) | "
              f"clear steps edited > {EDIT_THRESHOLD} | stuck episodes |\n"
              "| --- | --- | --- | --- | --- | --- | --- | --- |\n")
    lines = []
    for proposer, shielded in by_proposer(rows):
        alone = next((row.summary["unshielded"] for row in shielded
                      if "unshielded" in row.summary), None)
        if alone is not None:
            lines.append(row_line(f"{PROPOSER_LABELS[proposer]} alone", alone))
        lines += [row_line(row_label(row), row.summary) for row in shielded]
    checkpoints = sorted({row.checkpoint for row in rows})
    caption = (f"{layouts_caption(rows)}; `{'`, `'.join(checkpoints)}` "
               "(`results/` holds each row's command and episodes).\n\n")
    return caption + header + "".join(lines)


def row_label(row: ResultRow) -> str:
    """"scripted planner → editor", with " over realtime ROS" for a pipeline row."""
    summary = row.summary
    where = " over realtime ROS" if "pipeline" in summary else ""
    return f"{PROPOSER_LABELS[summary['proposals']]} → {SHIELD_LABELS[summary['shield']]}{where}"


def row_line(label: str, summary: dict) -> str:
    ratio = summary.get("episode_length_ratio")
    length = f"{summary['episode_length']:.0f}" + (
        f" ({ratio:.2f}×)" if ratio is not None and not _undefined(ratio) else "")
    cells = [
        label,
        f"{summary['success_rate']:.2f} ({_interval(summary['success_rate_ci95'])})",
        f"{1000 * summary['violation_rate']:.2f} "
        f"({_interval(summary['violation_rate_ci95'], 1000)})",
        f"{summary['violations']:,} of {summary['steps']:,}",
        f"{summary['violating_episodes']} of {summary['episodes']}",
        length,
        _percent(summary["clear_edited_share"]),
        "–" if summary["stuck_episodes"] is None  # not measured (the realtime pipeline)
        else f"{summary['stuck_episodes']} of {summary['episodes']}",
    ]
    return "| " + " | ".join(cells) + " |\n"


def models_table(rows: list[ResultRow]) -> str:
    """One line per checkpoint: behind its editor and (in brackets) alone, per proposer."""
    proposers = [proposer for proposer, _ in by_proposer(rows)]
    header = ("| shipped model | "
              + " | ".join(f"{PROPOSER_LABELS[p]} → editor (alone)" for p in proposers)
              + " | clear steps edited |\n| --- |" + " --- |" * (len(proposers) + 1) + "\n")
    lines = []
    for checkpoint, model_rows in by_checkpoint(rows):
        learned = {row.summary["proposals"]: row.summary for row in model_rows
                   if row.summary["shield"] == "learned" and "pipeline" not in row.summary}
        steps = model_rows[0].summary["steps_trained"]
        cells = [f"`{checkpoint}` ({steps / 1e6:.1f} M steps)"]
        cells += [models_cell(learned[p]) if p in learned else "–" for p in proposers]
        shares = [s["clear_edited_share"] for s in learned.values()
                  if not _undefined(s["clear_edited_share"])]
        low, high = (_percent(min(shares)), _percent(max(shares))) if shares else ("–", "–")
        cells.append(low if low == high else f"{low}–{high}")
        lines.append("| " + " | ".join(cells) + " |\n")
    caption = (f"{layouts_caption(rows)}; success / violating steps per episode behind the "
               "editor, the proposer alone in brackets.\n\n")
    return caption + header + "".join(lines)


def models_cell(summary: dict) -> str:
    alone = summary["unshielded"]
    return (f"{summary['success_rate']:.2f} / **{summary['violations_per_episode']:.2f}** "
            f"({alone['success_rate']:.2f} / {alone['violations_per_episode']:.2f})")


def bar_table(rows: list[ResultRow]) -> str:
    """Each checkpoint's editor behind its own UM against the bar, and by how much it misses:
    the factor over the rate, the success short of the bar."""
    header = ("| shipped model | success (95 % CI) | violations / 1,000 steps (95 % CI) | "
              "violating episodes | meets the bar | misses by |\n"
              "| --- | --- | --- | --- | --- | --- |\n")
    lines = []
    for checkpoint, model_rows in by_checkpoint(rows):
        own = [row.summary for row in model_rows if row.summary["proposals"] == "policy"
               and row.summary["shield"] == "learned" and "pipeline" not in row.summary]
        if len(own) != 1:
            raise ValueError(f"{checkpoint}: a bar table needs one own-UM editor row, "
                             f"found {len(own)}")
        summary = own[0]
        success, rate = summary["success_rate"], summary["violation_rate"]
        misses = []
        if success < BAR_SUCCESS:
            misses.append(f"{BAR_SUCCESS - success:.2f} success")
        if rate > BAR_VIOLATION_RATE:
            misses.append(f"{rate / BAR_VIOLATION_RATE:.1f}× the rate")
        cells = [
            f"`{checkpoint}`",
            f"{success:.2f} ({_interval(summary['success_rate_ci95'])})",
            f"{1000 * rate:.2f} ({_interval(summary['violation_rate_ci95'], 1000)})",
            f"{summary['violating_episodes']} of {summary['episodes']}",
            "yes" if meets_the_bar(success, rate) else "no",
            ", ".join(misses) or "–",
        ]
        lines.append("| " + " | ".join(cells) + " |\n")
    caption = (f"{layouts_caption(rows)}; the editor behind its own UM. The bar: success ≥ "
               f"{BAR_SUCCESS} at ≤ {1000 * BAR_VIOLATION_RATE:g} violating step per 1,000.\n\n")
    return caption + header + "".join(lines)


def by_proposer(rows: Iterable[ResultRow]) -> list[tuple[str, list[ResultRow]]]:
    """Rows grouped by proposer (PROPOSAL_SOURCES order), each by shield (SHIELDS order,
    the in-process row before the pipeline's)."""
    grouped = {proposer: sorted((row for row in rows if row.summary["proposals"] == proposer),
                                key=lambda row: (SHIELDS.index(row.summary["shield"]),
                                                 "pipeline" in row.summary))
               for proposer in PROPOSAL_SOURCES}
    return [(proposer, group) for proposer, group in grouped.items() if group]


def by_checkpoint(rows: Iterable[ResultRow]) -> list[tuple[str, list[ResultRow]]]:
    """Rows grouped by checkpoint, in the contract's task order."""
    grouped: dict[str, list[ResultRow]] = {}
    for row in rows:
        grouped.setdefault(row.checkpoint, []).append(row)
    return sorted(grouped.items(),
                  key=lambda item: contract.TASK_NAMES.index(item[1][0].summary["task"]))


def calibration_table(paths: list[Path]) -> str:
    """The robot-profile worlds' calibration (bench/calibrate_clutter.py): each proposer
    alone, success and collision episodes with 95 % Wilson intervals."""
    files = [load_calibration(path) for path in paths]
    layouts = {(data.clutter_version, data.seed) for data in files}
    if len(layouts) > 1:
        raise ValueError(f"calibration files of different world versions or seeds: {layouts}")
    version, seed = layouts.pop()
    header = ("| world | proposer alone | successes (rate, 95 % CI) | collision episodes (rate, "
              "95 % CI) | mean length (steps) |\n| --- | --- | --- | --- | --- |\n")
    lines = []
    for row in (row for data in files for row in data.rows):
        cells = [f"`{row.task}`", PROFILE_PROPOSER_LABELS[row.proposer],
                 f"{row.successes} of {row.episodes} ({row.successes / row.episodes:.3f}, "
                 f"{_interval(row.success_ci95)})",
                 f"{row.collision_episodes} of {row.episodes} "
                 f"({row.collision_episodes / row.episodes:.3f}, "
                 f"{_interval(row.collision_ci95)})",
                 f"{row.mean_steps:.0f}"]
        lines.append("| " + " | ".join(cells) + " |\n")
    caption = (f"Screening layouts (generators {seed}…), clutter world version {version}, no "
               "shield.\n\n")
    return caption + header + "".join(lines)


def backstop_sweep_table(paths: list[Path]) -> str:
    """The backstop's tuning (seditor-backstop-sweep): every setting of each sweep, its
    counts, and the one the fixed rule chose."""
    parts = []
    for path in paths:
        sweep = json.loads(path.read_text())
        header = ("| setting | success | violating episodes (steps) | stuck episodes | "
                  "mean length | |\n| --- | --- | --- | --- | --- | --- |\n")
        lines = [
            f"| {', '.join(f'`{key}` {value}' for key, value in row['grid'].items())} | "
            f"{row['success_rate']:.3f} | {row['violating_episodes']} of {row['episodes']:,} "
            f"({row['violations']}) | {row['stuck_episodes']} | {row['episode_length']:.0f} | "
            f"{'chosen' if row['grid'] == sweep['chosen'] else ''} |\n"
            for row in sweep["rows"]]
        caption = (f"`{sweep['task']}`: `{sweep['checkpoint']}` then the backstop, behind the "
                   f"{PROPOSER_LABELS[sweep['proposals']]}, {sweep['episodes']:,} screening "
                   f"episodes per setting (generators {sweep['seed']}…); chosen: "
                   f"{sweep['rule']}.\n\n")
        parts.append(caption + header + "".join(lines))
    return "\n".join(parts)


def bench_tables(paths: list[Path]) -> str:
    """Bench scripts' tables (results/bench/): each with its caption, date and command."""
    parts = []
    for path in paths:
        table = load_bench_table(path)
        parts.append(f"{table.caption} Measured {table.recorded}: `{table.command}`.\n\n"
                     "| " + " | ".join(table.columns) + " |\n"
                     + "|" + " --- |" * len(table.columns) + "\n"
                     + "".join("| " + " | ".join(row) + " |\n" for row in table.rows))
    return "\n".join(parts)


RENDERERS = {"rows": rows_table, "models": models_table, "bar": bar_table}
FILE_RENDERERS = {"calibration": calibration_table, "bench": bench_tables,
                  "backstop": backstop_sweep_table}
"""Kinds whose files are not result rows: they read their own."""
PROFILE_PROPOSER_LABELS = {**PROPOSER_LABELS, "follower": "naive goal follower",
                           "planner": "Nav2-like planner"}


def _undefined(value: float | None) -> bool:
    return value is None or math.isnan(value)


def _interval(bounds: list, scale: float = 1.0) -> str:
    low, high = bounds
    return "–" if _undefined(low) else f"{scale * low:.2f}–{scale * high:.2f}"


def _percent(share: float | None) -> str:
    return "–" if _undefined(share) else f"{100 * share:.1f} %"
