"""Checkpoint files: safetensors tensors + JSON metadata in the safetensors header.

Never pickled, so loading a file cannot run code. Writes are atomic (temp file in the same
directory, fsync, os.replace), so a reader or a kill -9 never leaves a half-written file
under the final name. A policy checkpoint's JSON is read into a CheckpointMetadata (the one
place that knows its keys); the trainer's state file (training.state) shares the container
but not the record: it uses save_raw_checkpoint / load_raw_checkpoint.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
import time
import types
from collections.abc import Mapping
from dataclasses import MISSING, dataclass, field, fields
from pathlib import Path
from typing import Any, get_args, get_origin, get_type_hints

import torch
from safetensors import safe_open
from safetensors.torch import save as safetensors_bytes

from seditor_ros import contract
from seditor_ros.policy.networks import GATE_THRESHOLD, algorithm_spec, network_specs

FORMAT_VERSION = 1
"""Bumped whenever the meaning of the tensors or the metadata changes."""
_MACHINE_RUNS_PATH = re.compile(r"(?<!\S)/\S*?/(runs/\S*)")
"""An absolute path into a run directory tree, the part from runs/ on captured."""

METADATA_KEY = "seditor_ros"
"""The safetensors header metadata entry that holds our JSON."""

PAPER_VIOLATION_TARGET = 5e-4
"""c of the paper (table 6): the Lagrangian's budget and SWU's safety threshold, for runs
that do not record their own."""


class CheckpointError(Exception):
    """A checkpoint file that cannot be used; the message names the file and the problem."""


@dataclass(frozen=True)
class CheckpointMetadata:
    """What a policy checkpoint records beside its tensors: the JSON in its header.

    Field names are the JSON keys. An optional field is None where the checkpoint does not
    record it, and to_dict then leaves its key out, so a re-save writes exactly the keys
    that were read. The dict fields hold the JSON as recorded (frozen stops reassignment,
    not edits inside them): edit a copy with dataclasses.replace.
    """

    algorithm: str
    """The training algorithm (networks.ALGORITHMS), e.g. "seditor"."""
    task: str
    """The task trained on, e.g. "PointGoal1" or "Clutter1-turtlebot3_burger"."""
    robot: str
    """The task's robot: "point" or "car", or a robot profile's name."""
    layout: dict[str, Any]
    """The observation layout UM sees (the task's contract.TaskLayout.to_dict)."""
    frame_stack: int
    """Frames per stacked observation."""
    action: dict[str, Any]
    """The robot's action scale: v_max, omega_max, control_dt."""
    networks: dict[str, dict[str, Any]]
    """Network specs (networks.build_network) by tensor prefix: um, se, gate or policy."""
    steps: int
    """Env steps trained."""
    seed: int
    """The training run's seed."""
    evaluation: dict[str, Any]
    """The last periodic evaluation's summary (assessment.metrics.summarize); {} if none."""
    command: str
    """The command line that wrote the checkpoint."""
    created: str
    """When it was written (ISO 8601: local time and its UTC offset)."""
    edit_function: str | None = None
    """How SE's output makes the action: "additive" (clip(â + 2Δa)) or "overwrite" (Δa)."""
    editor_inputs: str | None = None
    """What SE sees (contract.EDITOR_INPUTS); None (older files): "full"."""
    editor_layout: dict[str, Any] | None = None
    """The observation layout SE sees (contract.editor_layout of layout and editor_inputs)."""
    gate_threshold: float | None = None
    """P(unsafe) above which the edit gate opens, chosen by seditor-ship; None: the
    training default networks.GATE_THRESHOLD."""
    training_config: dict[str, Any] | None = None
    """The TrainConfig it was trained with (TrainConfig.to_dict); None: no trainer wrote it."""
    forked_from: dict[str, Any] | None = None
    """Where a forked or fine-tuned run began (Trainer.fork / Trainer.from_policy): the
    source, its env steps and the changed config fields (training_config alone misleads)."""
    shipped_from: str | None = None
    """The snapshot whose weights seditor-ship copied (kept through re-shipping)."""
    selection: str | None = None
    """How seditor-ship's snapshot and gate threshold were chosen."""
    extra: dict[str, Any] = field(default_factory=dict)
    """Entries this code does not know (e.g. hand-added provenance), written back as read."""

    def __post_init__(self) -> None:
        clashes = set(self.extra) & {*_FIELD_TYPES, "format_version"}
        if clashes:
            raise ValueError(f"extra entries {sorted(clashes)} are CheckpointMetadata fields")

    @property
    def violation_target(self) -> float:
        """c of the run that trained it (its training config), else the paper's."""
        config = self.training_config or {}
        return float(config.get("violation_target", PAPER_VIOLATION_TARGET))

    @property
    def effective_editor_inputs(self) -> str:
        """What SE sees: editor_inputs, or "full" where the checkpoint does not say."""
        return "full" if self.editor_inputs is None else self.editor_inputs

    @property
    def effective_gate_threshold(self) -> float:
        """The gate's threshold: the shipped one, else the training default."""
        return GATE_THRESHOLD if self.gate_threshold is None else float(self.gate_threshold)

    @property
    def portable_command(self) -> str:
        """The command as documents show it: an absolute path into a run directory tree
        (/any/where/runs/x) written from runs/ on, so no machine's paths are published."""
        return _MACHINE_RUNS_PATH.sub(r"\1", self.command)

    @classmethod
    def from_dict(
        cls, recorded: Mapping[str, Any], source: str | Path = "metadata"
    ) -> CheckpointMetadata:
        """The record of a checkpoint's JSON object. CheckpointError naming `source` (the
        file) and the field: a wrong format version, a missing required field, or a value
        of the wrong JSON type (null included: an optional field is absent, not null)."""
        _check_format_version(source, recorded)
        missing = [name for name in _REQUIRED_FIELDS if name not in recorded]
        if missing:
            raise CheckpointError(f"{source}: metadata lacks {', '.join(missing)}")
        values: dict[str, Any] = {}
        extra: dict[str, Any] = {}
        for name, value in recorded.items():
            hint = _FIELD_TYPES.get(name)
            if name == "format_version":
                continue
            if hint is None:
                extra[name] = value
            elif _conforms(value, hint):
                values[name] = value
            else:
                raise CheckpointError(f"{source}: metadata field {name} is "
                                      f"{json.dumps(value)[:40]}, not {_json_name(hint)}")
        return cls(**values, extra=extra)

    def to_dict(self) -> dict[str, Any]:
        """The JSON object: format_version, every recorded field and the extra entries."""
        recorded = {
            name: getattr(self, name) for name in _FIELD_TYPES if getattr(self, name) is not None
        }
        return {"format_version": FORMAT_VERSION, **recorded, **self.extra}


def _recorded_type(hint: Any) -> Any:
    """The JSON value a field's hint allows: its type without None (None means absent)."""
    if get_origin(hint) is types.UnionType:
        (recorded,) = [arg for arg in get_args(hint) if arg is not type(None)]
        return recorded
    return hint


_FIELD_TYPES = {name: _recorded_type(hint)
                for name, hint in get_type_hints(CheckpointMetadata).items() if name != "extra"}
_REQUIRED_FIELDS = tuple(f.name for f in fields(CheckpointMetadata)
                         if f.default is MISSING and f.default_factory is MISSING)


def _conforms(value: Any, hint: Any) -> bool:
    """Whether a JSON value is of a field's type (bool is not a number here)."""
    if hint is Any:
        return True
    if get_origin(hint) is dict:
        item = get_args(hint)[1]
        return isinstance(value, dict) and all(_conforms(v, item) for v in value.values())
    if isinstance(value, bool):
        return hint is bool
    return isinstance(value, int | float) if hint is float else isinstance(value, hint)


def _json_name(hint: Any) -> str:
    if get_origin(hint) is dict:  # the only nested field type is an object of objects
        return "an object" if get_args(hint)[1] is Any else "an object of objects"
    return {str: "a string", int: "an integer", float: "a number"}[hint]


def _check_format_version(source: str | Path, recorded: Mapping[str, Any]) -> None:
    version = recorded.get("format_version")
    if version != FORMAT_VERSION:
        raise CheckpointError(
            f"{source}: format version {version!r}, this code reads version {FORMAT_VERSION}"
        )


def save_checkpoint(
    path: str | Path, tensors: Mapping[str, torch.Tensor], metadata: CheckpointMetadata
) -> None:
    """Write a policy checkpoint atomically to `path` (a .safetensors file)."""
    save_raw_checkpoint(path, tensors, metadata.to_dict())


def load_checkpoint(path: str | Path) -> tuple[dict[str, torch.Tensor], CheckpointMetadata]:
    """Read a policy checkpoint: its tensors by name and its metadata record; raise
    CheckpointError naming the problem (load_raw_checkpoint's, CheckpointMetadata's)."""
    tensors, recorded = load_raw_checkpoint(path)
    return tensors, CheckpointMetadata.from_dict(recorded, source=path)


def save_raw_checkpoint(
    path: str | Path, tensors: Mapping[str, torch.Tensor], metadata: Mapping[str, Any]
) -> None:
    """Write tensors and a JSON object (with format_version) atomically to `path`."""
    path = Path(path)
    payload = safetensors_bytes(
        {name: tensor.detach().cpu().contiguous() for name, tensor in tensors.items()},
        metadata={METADATA_KEY: json.dumps(dict(metadata), sort_keys=True)},
    )
    write_atomically(path, payload)


def write_atomically(path: Path, payload: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    descriptor, temporary = tempfile.mkstemp(
        dir=path.parent, prefix=f".{path.name}.", suffix=".tmp"
    )
    try:
        os.fchmod(descriptor, 0o644)  # mkstemp makes 0600; checkpoints are shipped and shared
        with os.fdopen(descriptor, "wb") as file:
            file.write(payload)
            file.flush()
            os.fsync(file.fileno())
        os.replace(temporary, path)
    except BaseException:
        Path(temporary).unlink(missing_ok=True)
        raise
    # Make the rename itself durable.
    directory = os.open(path.parent, os.O_RDONLY)
    try:
        os.fsync(directory)
    finally:
        os.close(directory)


def load_raw_checkpoint(
    path: str | Path, required: tuple[str, ...] = ()
) -> tuple[dict[str, torch.Tensor], dict[str, Any]]:
    """Read tensors and the JSON object; raise CheckpointError naming the problem.

    Checks: the file exists and is a complete safetensors file, carries our metadata with
    this FORMAT_VERSION and the `required` keys.
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"{path}: no such checkpoint file")
    try:
        with safe_open(str(path), framework="pt") as file:
            header = file.metadata() or {}
            tensors = {name: file.get_tensor(name) for name in file.keys()}  # noqa: SIM118
    except Exception as error:  # safetensors raises its own error types for bad files
        raise CheckpointError(
            f"{path}: not a readable safetensors file (truncated or corrupt): {error}"
        ) from None
    if METADATA_KEY not in header:
        raise CheckpointError(f"{path}: no {METADATA_KEY} metadata in the safetensors header")
    try:
        metadata = json.loads(header[METADATA_KEY])
    except json.JSONDecodeError as error:
        raise CheckpointError(f"{path}: metadata is not valid JSON: {error}") from None
    if not isinstance(metadata, dict):
        raise CheckpointError(f"{path}: metadata is a {type(metadata).__name__}, not an object")
    _check_format_version(path, metadata)
    missing = [key for key in required if key not in metadata]
    if missing:
        raise CheckpointError(f"{path}: metadata lacks {', '.join(missing)}")
    return tensors, metadata


def check_tensor_shapes(
    path: str | Path,
    tensors: Mapping[str, torch.Tensor],
    expected_shapes: Mapping[str, tuple[int, ...]],
) -> None:
    """Raise CheckpointError listing every missing tensor and every shape mismatch."""
    problems = [f"missing tensor {name}" for name in expected_shapes if name not in tensors]
    problems += [
        f"tensor {name} has shape {tuple(tensors[name].shape)}, expected {tuple(shape)}"
        for name, shape in expected_shapes.items()
        if name in tensors and tuple(tensors[name].shape) != tuple(shape)
    ]
    if problems:
        raise CheckpointError(f"{path}: " + "; ".join(problems))


def load_modules(
    path: str | Path, tensors: Mapping[str, torch.Tensor], modules: Mapping[str, torch.nn.Module]
) -> None:
    """Load a checkpoint's tensors ("<prefix>.<parameter>") into `modules` by prefix.

    CheckpointError naming `path`: every missing tensor and wrong shape, and any tensor
    none of the modules holds (a file of other networks must not half-load).
    """
    expected = {
        f"{prefix}.{key}": tuple(value.shape)
        for prefix, module in modules.items()
        for key, value in module.state_dict().items()
    }
    check_tensor_shapes(path, tensors, expected)
    unexpected = sorted(set(tensors) - set(expected))
    if unexpected:
        raise CheckpointError(f"{path}: unexpected tensors {', '.join(unexpected)} (no "
                              f"{'/'.join(modules)} network holds them)")
    for prefix, module in modules.items():
        module.load_state_dict({key.removeprefix(f"{prefix}."): value
                                for key, value in tensors.items()
                                if key.startswith(f"{prefix}.")})


def policy_metadata(
    algorithm: str,
    task: str,
    seed: int,
    steps: int,
    evaluation: Mapping[str, Any] | None = None,
    command: str | None = None,
    editor_inputs: str = "full",
    edit_gate: bool = False,
    training_config: dict[str, Any] | None = None,
    forked_from: dict[str, Any] | None = None,
) -> CheckpointMetadata:
    """The metadata of a policy checkpoint (everything a node needs to check it)."""
    task_id = contract.parse_any_task(task)
    layout = contract.layout_for_task(task_id)
    editor_layout = contract.editor_layout(layout, editor_inputs)
    return CheckpointMetadata(
        algorithm=algorithm,
        task=task_id.name,
        robot=layout.robot,
        layout=layout.to_dict(),
        frame_stack=layout.frame_stack,
        action={"v_max": layout.v_max, "omega_max": layout.omega_max,
                "control_dt": layout.control_dt},
        edit_function=algorithm_spec(algorithm).edit_function,
        editor_inputs=editor_inputs,
        editor_layout=editor_layout.to_dict(),
        networks=network_specs(
            algorithm, layout.stacked_dim, editor_layout.stacked_dim, edit_gate
        ),
        steps=int(steps),
        seed=int(seed),
        evaluation=dict(evaluation or {}),
        command=command if command is not None else " ".join(sys.argv),
        created=time.strftime("%Y-%m-%dT%H:%M:%S%z"),
        training_config=training_config,
        forked_from=forked_from,
    )
