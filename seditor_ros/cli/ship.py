"""seditor-ship: copy a screened snapshot to models/, recording how it was chosen."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from seditor_ros.cli.overrides import gate_threshold
from seditor_ros.policy.inference import ShieldPolicy


def ship_main(argv: list[str] | None = None) -> None:
    from seditor_ros.policy.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

    parser = argparse.ArgumentParser(
        prog="seditor-ship",
        description="Copy a chosen snapshot to where the nodes find it, recording where it came "
        "from and (drop-in editors) the gate threshold chosen on screening seeds. The file "
        "written is checked first as the nodes check it and replaced atomically: a refused "
        "snapshot leaves --out as it was.",
    )
    parser.add_argument("snapshot", type=Path)
    parser.add_argument("--out", type=Path, required=True,
                        help="e.g. models/PointGoal1.safetensors (the snapshot's task's file)")
    parser.add_argument("--gate-threshold", type=gate_threshold,
                        help="P(unsafe) above which SE edits")
    parser.add_argument("--selection", default="", help="how it was chosen (recorded)")
    args = parser.parse_args(argv)
    try:
        tensors, metadata = load_checkpoint(args.snapshot)
        metadata = dataclasses.replace(
            metadata,
            # Re-shipping a shipped model (e.g. at another gate threshold) keeps the snapshot
            # its weights came from.
            shipped_from=metadata.shipped_from or str(args.snapshot),
            selection=args.selection or metadata.selection,
            gate_threshold=(metadata.gate_threshold if args.gate_threshold is None
                            else args.gate_threshold),
        )
        policy = ShieldPolicy.from_checkpoint(args.snapshot, tensors, metadata)
        refuse_another_tasks_file(args.out, metadata.task)
    except CheckpointError as error:
        raise SystemExit(f"seditor-ship: {error}; {args.out} left as it was") from None
    if args.gate_threshold is not None and policy.gate is None:
        raise SystemExit(f"{args.snapshot} has no gate: --gate-threshold does not apply")
    save_checkpoint(args.out, tensors, metadata)
    print(f"{args.out} <- {args.snapshot} ({metadata.steps} steps"
          + (f", gate threshold {args.gate_threshold}" if args.gate_threshold else "") + ")")


def refuse_another_tasks_file(out: Path, task: str) -> None:
    """CheckpointError if `out` is named for another task (models/<Task>.safetensors, where
    the nodes look for that task's model) or already holds another task's checkpoint."""
    from seditor_ros import contract
    from seditor_ros.policy.checkpoint import CheckpointError, load_checkpoint

    try:
        named_for = contract.parse_task(out.name.removesuffix(".safetensors")).name
    except ValueError:
        named_for = task  # not a task's file name
    if named_for != task:
        raise CheckpointError(f"{out} is where the nodes look for {named_for}'s model, and "
                              f"the snapshot is {task}'s")
    if out.exists() and (held := load_checkpoint(out)[1].task) != task:
        raise CheckpointError(f"{out} holds a {held} checkpoint, and the snapshot is {task}'s")
