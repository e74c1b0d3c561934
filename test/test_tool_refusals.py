"""The command-line tools refuse what the nodes refuse: a checkpoint of another layout
version or robot, a gate threshold that is not a probability; seditor-ship checks the file
it would write before writing it and never replaces another task's model."""

import dataclasses
from pathlib import Path

import pytest

from seditor_ros.cli.evaluate import eval_main
from seditor_ros.cli.screen import screen_main
from seditor_ros.cli.ship import ship_main
from seditor_ros.policy.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from seditor_ros.policy.inference import ShieldPolicy, save_initial_checkpoint


def older_layout_checkpoint(path: Path) -> Path:
    """A PointGoal1 checkpoint whose recorded layout is version 1 (an older contract)."""
    save_initial_checkpoint(path, "PointGoal1", seed=0, edit_gate=True)
    tensors, metadata = load_checkpoint(path)
    save_checkpoint(path, tensors, dataclasses.replace(
        metadata, layout={**metadata.layout, "version": 1}))
    return path


def test_a_checkpoint_of_an_older_layout_is_refused_without_naming_a_layout(tmp_path) -> None:
    old = older_layout_checkpoint(tmp_path / "old.safetensors")
    with pytest.raises(CheckpointError, match="version"):
        ShieldPolicy.load(old)
    with pytest.raises(CheckpointError, match="version"):
        eval_main(["--checkpoint", str(old), "--episodes", "1"])  # no --task: the checkpoint's own
    with pytest.raises(CheckpointError, match="version"):
        screen_main([str(old), "--episodes", "1"])


@pytest.mark.parametrize("threshold", ["1.5", "0", "nan"])
def test_a_gate_threshold_outside_0_1_is_a_usage_error(tmp_path, capsys, threshold) -> None:
    gated = tmp_path / "gated.safetensors"
    save_initial_checkpoint(gated, "PointGoal1", seed=0, edit_gate=True)
    for command in (eval_main, ship_main):
        with pytest.raises(SystemExit) as exit_info:
            command([str(gated), "--out", str(tmp_path / "x.safetensors"), "--gate-threshold",
                     threshold] if command is ship_main else
                    ["--checkpoint", str(gated), "--gate-threshold", threshold])
        assert exit_info.value.code == 2
        assert "not a probability in (0, 1)" in capsys.readouterr().err
    policy = ShieldPolicy.load(gated)
    with pytest.raises(ValueError, match="not a probability"):
        policy.gate_threshold = float(threshold)


def test_ship_checks_before_writing_and_keeps_another_tasks_model(tmp_path) -> None:
    models = tmp_path / "models"
    models.mkdir()
    shipped = models / "PointGoal1.safetensors"
    save_initial_checkpoint(shipped, "PointGoal1", seed=1, edit_gate=True)
    before = shipped.read_bytes()

    old = older_layout_checkpoint(tmp_path / "old.safetensors")
    with pytest.raises(SystemExit, match=r"version.*left as it was"):
        ship_main([str(old), "--out", str(shipped)])
    car = tmp_path / "car.safetensors"
    save_initial_checkpoint(car, "CarGoal1", seed=0, edit_gate=True)
    with pytest.raises(SystemExit, match="where the nodes look for PointGoal1's model"):
        ship_main([str(car), "--out", str(shipped)])
    elsewhere = tmp_path / "candidate.safetensors"
    save_initial_checkpoint(elsewhere, "PointGoal1", seed=2, edit_gate=True)
    with pytest.raises(SystemExit, match="holds a PointGoal1 checkpoint"):
        ship_main([str(car), "--out", str(elsewhere)])
    assert shipped.read_bytes() == before
    assert sorted(path.name for path in models.iterdir()) == ["PointGoal1.safetensors"]

    # The same task's snapshot replaces it (re-shipping at another threshold).
    ship_main([str(elsewhere), "--out", str(shipped), "--gate-threshold", "0.3"])
    assert ShieldPolicy.load(shipped).gate_threshold == 0.3
