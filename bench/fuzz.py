"""Fuzzing with a larger budget: the hypothesis properties of the fuzz tests
(test/fuzz_properties.py, the one definition test_fuzz_inputs and test_fuzz_checkpoints
run with a few fixed examples), each on each of its targets, with fresh random examples.

Prints, per property and target, the examples tried (runs of the property, shrinking
included: a failing property is replayed while hypothesis minimises its example), the
failures found (distinct errors; hypothesis reports each with its minimal example; one
that passes when replayed is reported as flaky), the time taken, and the falsifying example
of each failure; then the total time. Exits 1 when a property failed.

    .venv/bin/python bench/fuzz.py                        # 500 examples per property
    .venv/bin/python bench/fuzz.py --examples 5000 --only hostile_proposal_stamps
    .venv/bin/python bench/fuzz.py --seed 3 --json        # reproducible, machine-readable
"""

from __future__ import annotations

import argparse
import json
import os
import random
import sys
import tempfile
import time
import traceback
from dataclasses import asdict, dataclass, field
from pathlib import Path

from hypothesis import HealthCheck, Phase, given, seed, settings
from hypothesis.errors import FlakyFailure

# The properties live with the tests; DDS stays on this machine, on a domain of its own,
# before anything imports rclpy.
sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "test"))
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))

import fuzz_properties as properties
from rclpy.logging import LoggingSeverity
from rclpy.node import Node

from seditor_ros.assessment.results import save_bench_table


@dataclass
class Failure:
    error: str
    example: list[str]
    """Hypothesis's notes: the falsifying example (and the draws of st.data())."""


@dataclass
class Result:
    property: str
    target: str
    examples: int
    seconds: float
    failures: list[Failure] = field(default_factory=list)
    first_failure_at: int | None = None
    """The number of the example that failed first (before shrinking)."""


def run(prop: properties.FuzzProperty, target: object, target_name: str, examples: int,
        random_seed: int) -> Result:
    """Run one property on one opened target for `examples` fresh examples."""
    result = Result(prop.name, target_name, 0, 0.0)

    def check(example: dict) -> None:
        result.examples += 1
        try:
            prop(target, example)
        except Exception:
            if result.first_failure_at is None:
                result.first_failure_at = result.examples
            raise

    check.__name__ = check.__qualname__ = prop.name  # as hypothesis names the example
    test = seed(random_seed)(settings(
        max_examples=examples, deadline=None, database=None, derandomize=False,
        suppress_health_check=list(HealthCheck),
        # No explain phase: it would point at this wrapper's lines, not the property's.
        phases=[Phase.explicit, Phase.generate, Phase.shrink],
    )(given(example=prop.examples)(check)))
    start = time.perf_counter()
    try:
        test()
    except FlakyFailure as error:
        # Failed once, passed when replayed: a timing-dependent failure (a stall longer
        # than a timeout makes the node fail safe), reported with where it failed.
        result.failures = [_failure(e, flaky=True) for e in error.exceptions]
    except Exception as error:
        # Several distinct bugs come as one group, each with its own minimal example.
        errors = error.exceptions if isinstance(error, ExceptionGroup) else (error,)
        result.failures = [_failure(e) for e in errors]
    result.seconds = time.perf_counter() - start
    return result


def _failure(error: BaseException, flaky: bool = False) -> Failure:
    """The error's first line and where it was raised (the innermost frame of ours)."""
    frames = traceback.extract_tb(error.__traceback__)
    frame = next((f for f in reversed(frames) if "site-packages" not in f.filename), frames[-1])
    lines = [line for line in str(error).splitlines() if line.strip()]
    message = f"{type(error).__name__}: {lines[0].strip() if lines else ''}"
    return Failure(f"{'flaky ' if flaky else ''}{message} ({Path(frame.filename).name}:"
                   f"{frame.lineno})", list(getattr(error, "__notes__", [])))


def run_all(selected: list[properties.FuzzProperty], examples: int, random_seed: int,
            node_logs: bool = False) -> list[Result]:
    """Each target opened once (a node, a checkpoint), for every property that uses it."""
    targets = list(dict.fromkeys(target for prop in selected for target in prop.targets))
    results = []
    with tempfile.TemporaryDirectory() as scratch:
        for index, target in enumerate(targets):
            with target.open(Path(scratch) / str(index)) as opened:
                if isinstance(opened, Node) and not node_logs:
                    # Every hostile example logs its fail-safe cause: thousands of lines.
                    opened.get_logger().set_level(LoggingSeverity.FATAL)
                results += [run(prop, opened, target.name, examples, random_seed)
                            for prop in selected if target in prop.targets]
    order = {prop.name: index for index, prop in enumerate(selected)}
    return sorted(results, key=lambda result: order[result.property])


def print_table(results: list[Result], total_seconds: float) -> None:
    rows = [("property", "target", "examples", "failures", "seconds")]
    rows += [(r.property, r.target, str(r.examples), str(len(r.failures)), f"{r.seconds:.1f}")
             for r in results]
    widths = [max(len(row[column]) for row in rows) for column in range(len(rows[0]))]
    for number, row in enumerate(rows):
        print("  ".join(cell.ljust(width) if column < 2 else cell.rjust(width)
                        for column, (cell, width) in enumerate(zip(row, widths, strict=True))))
        if number == 0:
            print("  ".join("-" * width for width in widths))
    for result in results:
        for failure in result.failures:
            print(f"\n{result.property} on {result.target} (first failed at example "
                  f"{result.first_failure_at}): {failure.error}")
            for note in failure.example:
                print("    " + note.replace("\n", "\n    "))
    print(f"\ntotal: {sum(r.examples for r in results)} examples, "
          f"{sum(len(r.failures) for r in results)} failures, {total_seconds:.1f} s")


def main() -> None:
    names = [prop.name for prop in properties.PROPERTIES]
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--examples", type=int, default=500,
                        help="examples per property and target (default 500)")
    parser.add_argument("--only", nargs="+", choices=names, metavar="NAME",
                        help=f"properties to run (default: all): {', '.join(names)}")
    parser.add_argument("--seed", type=int, help="hypothesis seed (default: a random one)")
    parser.add_argument("--json", action="store_true", help="print JSON instead of a table")
    parser.add_argument("--record", type=Path, metavar="TABLE.json",
                        help="also write the table as data (seditor-report's bench kind)")
    parser.add_argument("--node-logs", action="store_true",
                        help="show the nodes' log (each fail-safe cause) on stderr")
    args = parser.parse_args()
    random_seed = args.seed if args.seed is not None else random.randrange(2**32)
    selected = [prop for prop in properties.PROPERTIES if not args.only or prop.name in args.only]
    start = time.perf_counter()
    results = run_all(selected, args.examples, random_seed, args.node_logs)
    total = time.perf_counter() - start
    if args.json:
        print(json.dumps({"seed": random_seed, "examples_per_property": args.examples,
                          "seconds": total, "results": [asdict(r) for r in results]}, indent=2))
    else:
        print(f"seed {random_seed}, {args.examples} examples per property and target\n")
        print_table(results, total)
    if args.record:
        save_bench_table(
            args.record, __file__, sys.argv[1:],
            f"Hostile inputs, hypothesis seed {random_seed}, {args.examples} examples per "
            f"property and target: {sum(r.examples for r in results):,} examples, "
            f"{sum(len(r.failures) for r in results)} failures, {total:.0f} s.",
            ["property", "target", "examples", "failures"],
            [[r.property, r.target, f"{r.examples:,}", str(len(r.failures))] for r in results])
    raise SystemExit(1 if any(result.failures for result in results) else 0)


if __name__ == "__main__":
    main()
