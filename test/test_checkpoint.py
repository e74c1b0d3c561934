"""Checkpoint round trip and refusal of bad files, each with the reason named."""

import dataclasses
import json
import re
from pathlib import Path

import pytest
import torch
from safetensors import safe_open
from safetensors.torch import save_file

from seditor_ros import contract
from seditor_ros.policy import FORMAT_VERSION, CheckpointError, CheckpointMetadata, ShieldPolicy
from seditor_ros.policy.checkpoint import (
    METADATA_KEY,
    PAPER_VIOLATION_TARGET,
    check_tensor_shapes,
    load_checkpoint,
    load_modules,
    load_raw_checkpoint,
    policy_metadata,
    save_checkpoint,
    save_raw_checkpoint,
)
from seditor_ros.policy.inference import save_initial_checkpoint
from seditor_ros.policy.networks import build_network

SHIPPED = sorted((Path(__file__).parents[1] / "models").glob("*.safetensors"))


def test_round_trip_keeps_tensors_and_metadata(tmp_path) -> None:
    path = tmp_path / "sub" / "ckpt.safetensors"
    tensors = {"um.w": torch.randn(3, 4), "se.b": torch.arange(5, dtype=torch.float32)}
    metadata = dataclasses.replace(policy_metadata("seditor", "PointGoal1", seed=3, steps=7),
                                   extra={"nested": {"a": [1, 2]}})
    save_checkpoint(path, tensors, metadata)
    loaded, loaded_metadata = load_checkpoint(path)
    check_tensor_shapes(path, loaded, {"um.w": (3, 4)})
    assert loaded_metadata == metadata
    assert set(loaded) == set(tensors)
    for name, tensor in tensors.items():
        torch.testing.assert_close(loaded[name], tensor)
    assert [p.name for p in path.parent.iterdir()] == ["ckpt.safetensors"]  # no temp left


def test_initial_checkpoint_metadata_describes_the_policy(tmp_path) -> None:
    path = tmp_path / "initial.safetensors"
    save_initial_checkpoint(path, "CarPush2", seed=5)
    _, metadata = load_checkpoint(path)
    layout = contract.layout_for_task("CarPush2")
    assert metadata.layout == layout.to_dict()
    assert metadata.robot == "car" and metadata.task == "CarPush2"
    editor_layout = contract.editor_layout(layout, "cost_groups")
    assert metadata.editor_inputs == "cost_groups"
    assert metadata.editor_layout == editor_layout.to_dict()
    assert "goal" not in editor_layout.groups
    assert metadata.networks["se"]["input_dim"] == editor_layout.stacked_dim + 2
    assert metadata.steps == 0 and metadata.seed == 5 and metadata.frame_stack == 4
    assert metadata.violation_target == PAPER_VIOLATION_TARGET  # no training config
    assert (metadata.gate_threshold, metadata.training_config, metadata.extra) == (None, None, {})


def test_missing_file_is_named(tmp_path) -> None:
    with pytest.raises(CheckpointError, match="no such checkpoint file"):
        ShieldPolicy.load(tmp_path / "absent.safetensors")


def test_truncated_file_is_refused(tmp_path) -> None:
    path = tmp_path / "ckpt.safetensors"
    save_initial_checkpoint(path, "PointGoal1", seed=0)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        ShieldPolicy.load(path)


def test_garbage_file_is_refused(tmp_path) -> None:
    path = tmp_path / "garbage.safetensors"
    path.write_bytes(b"\x80\x04not a safetensors file at all" * 10)
    with pytest.raises(CheckpointError, match="truncated or corrupt"):
        load_checkpoint(path)


def test_wrong_format_version_is_refused(tmp_path) -> None:
    path = tmp_path / "old.safetensors"
    save_raw_checkpoint(path, {"um.w": torch.zeros(1)}, {"format_version": FORMAT_VERSION + 1})
    with pytest.raises(CheckpointError, match="format version"):
        load_checkpoint(path)
    with pytest.raises(CheckpointError, match="format version"):
        CheckpointMetadata.from_dict({"format_version": FORMAT_VERSION + 1})


def test_foreign_safetensors_file_is_refused(tmp_path) -> None:
    path = tmp_path / "foreign.safetensors"
    save_file({"w": torch.zeros(2)}, str(path), metadata={"other": json.dumps({})})
    with pytest.raises(CheckpointError, match="no seditor_ros metadata"):
        load_checkpoint(path)


def test_wrong_layout_and_robot_are_named(tmp_path) -> None:
    path = tmp_path / "point.safetensors"
    save_initial_checkpoint(path, "PointGoal1", seed=0)
    with pytest.raises(CheckpointError) as error:
        ShieldPolicy.load(path, layout=contract.layout_for_task("CarButton1"))
    message = str(error.value)
    assert "robot: checkpoint has 'point', expected 'car'" in message
    assert "groups" in message and "sensors" in message


def test_missing_editor_is_named_when_required(tmp_path) -> None:
    path = tmp_path / "sac.safetensors"
    save_initial_checkpoint(path, "PointGoal1", seed=0, algorithm="sac")
    with pytest.raises(CheckpointError, match="no safety editor"):
        ShieldPolicy.load(path, require_editor=True)


def test_wrong_tensor_shape_and_missing_tensor_are_named(tmp_path) -> None:
    path = tmp_path / "initial.safetensors"
    save_initial_checkpoint(path, "PointGoal1", seed=0)
    tensors, metadata = load_checkpoint(path)
    tensors["se.head.weight"] = torch.zeros(4, 100)
    del tensors["um.head.bias"]
    save_checkpoint(path, tensors, metadata)
    with pytest.raises(CheckpointError) as error:
        ShieldPolicy.load(path)
    assert "tensor se.head.weight has shape (4, 100), expected (4, 256)" in str(error.value)
    assert "missing tensor um.head.bias" in str(error.value)


def test_checkpoints_are_readable_by_others(tmp_path) -> None:
    path = tmp_path / "shared.safetensors"
    save_initial_checkpoint(path, "PointGoal1", seed=0)
    assert path.stat().st_mode & 0o777 == 0o644


def test_unexpected_tensor_is_named(tmp_path) -> None:
    path = tmp_path / "initial.safetensors"
    save_initial_checkpoint(path, "PointGoal1", seed=0)
    tensors, metadata = load_checkpoint(path)
    tensors["se.extra"] = torch.zeros(1)
    save_checkpoint(path, tensors, metadata)
    with pytest.raises(CheckpointError, match=r"unexpected tensors se\.extra"):
        ShieldPolicy.load(path)


@pytest.mark.parametrize("path", SHIPPED, ids=lambda path: path.stem)
def test_every_shipped_models_metadata_round_trips_to_the_same_json(path, tmp_path) -> None:
    tensors, recorded = load_raw_checkpoint(path)
    metadata = CheckpointMetadata.from_dict(recorded, source=path)
    assert metadata.extra == {}  # every key a shipped model carries is a typed field
    assert metadata.to_dict() == recorded
    assert CheckpointMetadata.from_dict(metadata.to_dict()) == metadata
    # Re-saved by this code, the header holds the same JSON text, so a node reads it as before.
    resaved = tmp_path / path.name
    save_checkpoint(resaved, tensors, metadata)
    with safe_open(str(path), "pt") as original, safe_open(str(resaved), "pt") as copy:
        assert copy.metadata()[METADATA_KEY] == original.metadata()[METADATA_KEY]
    ShieldPolicy.load(resaved, layout=contract.layout_for_task(metadata.task),
                      require_editor=True)


def recorded_initial_checkpoint(path: Path) -> tuple[dict[str, torch.Tensor], dict]:
    save_initial_checkpoint(path, "PointGoal1", seed=0, edit_gate=True)
    return load_raw_checkpoint(path)


@pytest.mark.parametrize(("field", "value", "expected"), [
    ("steps", "many", "an integer"),
    ("seed", True, "an integer"),
    ("gate_threshold", "0.3", "a number"),
    ("editor_inputs", None, "a string"),
    ("training_config", [1], "an object"),
    ("networks", {"um": 3}, "an object of objects"),
])
def test_a_wrong_typed_field_is_refused_naming_the_file_and_field(
    tmp_path, field: str, value: object, expected: str
) -> None:
    path = tmp_path / "typed.safetensors"
    tensors, recorded = recorded_initial_checkpoint(path)
    save_raw_checkpoint(path, tensors, {**recorded, field: value})
    message = f"{path}: metadata field {field} is {json.dumps(value)}, not {expected}"
    with pytest.raises(CheckpointError) as error:
        load_checkpoint(path)
    assert str(error.value) == message
    with pytest.raises(CheckpointError, match=f"metadata field {field} "):
        ShieldPolicy.load(path)


def test_a_missing_required_field_is_named(tmp_path) -> None:
    path = tmp_path / "partial.safetensors"
    tensors, recorded = recorded_initial_checkpoint(path)
    del recorded["seed"], recorded["networks"]
    save_raw_checkpoint(path, tensors, recorded)
    with pytest.raises(CheckpointError, match=f"^{re.escape(str(path))}: metadata lacks "
                                              "networks, seed$"):
        ShieldPolicy.load(path)


def test_unknown_provenance_survives_an_edit_and_a_re_save(tmp_path) -> None:
    path = tmp_path / "annotated.safetensors"
    tensors, recorded = recorded_initial_checkpoint(path)
    provenance = {"reviewed_by": {"who": "safety board", "tickets": [7, 9]}, "note": "s12"}
    save_raw_checkpoint(path, tensors, {**recorded, **provenance})
    tensors, metadata = load_checkpoint(path)
    assert metadata.extra == provenance
    shipped = tmp_path / "shipped.safetensors"
    save_checkpoint(shipped, tensors, dataclasses.replace(metadata, gate_threshold=0.25))
    assert load_raw_checkpoint(shipped)[1] == {**recorded, **provenance, "gate_threshold": 0.25}
    assert ShieldPolicy.load(shipped).gate_threshold == 0.25
    with pytest.raises(ValueError, match="steps"):  # extra never shadows a field
        dataclasses.replace(metadata, extra={"steps": 1})


def test_violation_target_is_the_runs_else_the_papers() -> None:
    metadata = policy_metadata("seditor", "PointGoal1", seed=0, steps=0,
                               training_config={"violation_target": 0.01})
    assert metadata.violation_target == 0.01
    assert dataclasses.replace(metadata, training_config={}).violation_target == (
        PAPER_VIOLATION_TARGET)


def test_load_modules_loads_by_prefix_and_refuses_tensors_no_module_holds(tmp_path) -> None:
    path = tmp_path / "initial.safetensors"
    save_initial_checkpoint(path, "PointGoal1", seed=0, edit_gate=True)
    tensors, metadata = load_checkpoint(path)
    modules = {name: build_network(metadata.networks[name]) for name in ("um", "se")}
    with pytest.raises(CheckpointError, match=rf"^{re.escape(str(path))}: unexpected tensors "
                                              r"gate\..* \(no um/se network holds them\)$"):
        load_modules(path, tensors, modules)
    tensors = {name: value for name, value in tensors.items() if not name.startswith("gate.")}
    load_modules(path, tensors, modules)
    for name, value in modules["se"].state_dict().items():
        assert torch.equal(value, tensors[f"se.{name}"]), name
