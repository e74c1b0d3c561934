"""seditor-ship: copy a screened snapshot to models/, recording how it was chosen."""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

from seditor_ros.policy.inference import ShieldPolicy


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
    if args.gate_threshold is not None and policy.gate is None:
        raise SystemExit(f"{args.snapshot} has no gate: --gate-threshold does not apply")
    metadata = dataclasses.replace(
        metadata,
        # Re-shipping a shipped model (e.g. at another gate threshold) keeps the snapshot its
        # weights came from.
        shipped_from=str(args.snapshot) if metadata.shipped_from is None else metadata.shipped_from,
        selection=args.selection or metadata.selection,
        gate_threshold=(metadata.gate_threshold if args.gate_threshold is None
                        else args.gate_threshold),
    )
    save_checkpoint(args.out, tensors, metadata)
    ShieldPolicy.load(args.out)
    print(f"{args.out} <- {args.snapshot} ({metadata.steps} steps"
          + (f", gate threshold {args.gate_threshold}" if args.gate_threshold else "") + ")")
