"""A robot-profile task goes through the same trainer, checkpoints and evaluation as a Safety
Gym task: seditor-train writes a checkpoint that records the profile, its editor sees no
goal, seditor-eval runs behind every profile proposer and shield, and what is not built for
profiles yet (videos) is refused with the reason."""

import dataclasses
import json

import numpy as np
import pytest

from seditor_ros import contract
from seditor_ros.cli.evaluate import eval_main
from seditor_ros.cli.train import train_main
from seditor_ros.policy.checkpoint import CheckpointError, load_checkpoint, save_checkpoint
from seditor_ros.policy.inference import ShieldPolicy, save_initial_checkpoint
from seditor_ros.proposers import PROFILE_PROPOSERS
from seditor_ros.runs import POLICY_FILE

TASK = "Clutter1-jackal"
"""The profile world with the shortest episodes (2 m/s in a 10 m arena)."""


def test_seditor_train_on_a_profile_task_writes_a_checkpoint_of_its_profile(tmp_path) -> None:
    run_dir = tmp_path / "run"
    train_main(["--task", "Clutter1-turtlebot3_burger", "--env-steps", "400", "--run-dir",
                str(run_dir), "--no-progress", "--set", "initial_random_steps=200",
                "--set", "num_envs=4", "--set", "eval_interval=100000"])
    policy = ShieldPolicy.load(run_dir / POLICY_FILE)
    metadata = policy.metadata
    assert metadata.task == "Clutter1-turtlebot3_burger" and metadata.steps >= 400
    assert metadata.robot == "turtlebot3_burger"
    assert metadata.layout["scan"]["rays"] == 360 and metadata.layout["goal"] is True
    assert metadata.action == {"v_max": 0.22, "omega_max": 2.84, "control_dt": 0.05}
    assert metadata.editor_layout["goal"] is False


def test_the_drop_in_editor_of_a_profile_sees_the_scan_and_the_twist_not_the_goal(
        tmp_path) -> None:
    checkpoint = tmp_path / "ungated.safetensors"
    save_initial_checkpoint(checkpoint, TASK, seed=0, editor_inputs="cost_groups")
    policy = ShieldPolicy.load(checkpoint)
    assert policy.editor_layout.stacked_dim == (contract.SCAN_SECTORS + 2) * 4
    frames = np.random.default_rng(0).random((3, 4, policy.layout.frame_dim), np.float32)

    def edited(frames: np.ndarray) -> np.ndarray:
        return policy.editor_observation(frames.reshape(3, -1))

    goal_moved, obstacle_moved = frames.copy(), frames.copy()
    goal_moved[:, :, -3:] = 0.5  # the goal is a frame's last three columns
    obstacle_moved[:, :, 0] = 0.9  # an obstacle in sector 0
    assert np.array_equal(edited(goal_moved), edited(frames))
    assert not np.array_equal(edited(obstacle_moved), edited(frames))


def changed_layout_checkpoint(tmp_path, **changes):
    path = tmp_path / "changed.safetensors"
    save_initial_checkpoint(path, TASK, seed=0, editor_inputs="cost_groups", edit_gate=True)
    tensors, metadata = load_checkpoint(path)
    save_checkpoint(path, tensors, dataclasses.replace(
        metadata, layout={**metadata.layout, **changes}))
    return path


def test_a_checkpoint_of_another_scan_or_robot_is_refused_naming_the_difference(
        tmp_path) -> None:
    other_scan = {**contract.layout_for_task(TASK).to_dict()["scan"], "rays": 720}
    with pytest.raises(CheckpointError, match=r"scan: checkpoint has .*'rays': 720"):
        ShieldPolicy.load(changed_layout_checkpoint(tmp_path, scan=other_scan))
    with pytest.raises(CheckpointError, match="robot"):
        ShieldPolicy.load(changed_layout_checkpoint(tmp_path), contract.layout_for_task(
            "Clutter1-turtlebot3_burger"))
    with pytest.raises(CheckpointError, match="robot"):
        ShieldPolicy.load(changed_layout_checkpoint(tmp_path),
                          contract.layout_for_task("PointGoal1"))


@pytest.mark.parametrize("proposer", PROFILE_PROPOSERS)
def test_seditor_eval_runs_behind_every_profile_proposer(tmp_path, capsys, proposer) -> None:
    checkpoint = tmp_path / "initial.safetensors"
    save_initial_checkpoint(checkpoint, TASK, seed=0, editor_inputs="cost_groups",
                            edit_gate=True)
    eval_main(["--checkpoint", str(checkpoint), "--episodes", "2", "--proposals", proposer,
               "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert summary["task"] == TASK and summary["proposals"] == proposer
    assert summary["episodes"] == 2 and summary["unshielded"]["episodes"] == 2
    assert summary["steps"] > 0


@pytest.mark.parametrize("shield", ["rule", "chained"])
def test_the_rule_shield_acts_on_a_profiles_footprint_in_seditor_eval(tmp_path, capsys,
                                                                      shield) -> None:
    """The naive follower drives into obstacles; the rule shield on the Jackal's rectangle
    (alone, or after the editor) cuts its violating steps on the same layouts."""
    checkpoint = tmp_path / "initial.safetensors"
    save_initial_checkpoint(checkpoint, TASK, seed=0, editor_inputs="cost_groups",
                            edit_gate=True)
    eval_main(["--checkpoint", str(checkpoint), "--episodes", "4", "--proposals", "follower",
               "--shield", shield, "--json"])
    summary = json.loads(capsys.readouterr().out)
    assert summary["rule_parameters"]["robot"] == "jackal"
    assert summary["unshielded"]["violations"] > 0
    assert summary["violations"] < summary["unshielded"]["violations"] / 2


def test_what_profiles_lack_yet_is_refused_with_the_reason(tmp_path, capsys) -> None:
    checkpoint = tmp_path / "initial.safetensors"
    save_initial_checkpoint(checkpoint, TASK, seed=0)
    with pytest.raises(SystemExit):
        eval_main(["--checkpoint", str(checkpoint), "--episodes", "1", "--video", "x.gif"])
    assert "do not render yet" in capsys.readouterr().err
    safety_gym = tmp_path / "point.safetensors"
    save_initial_checkpoint(safety_gym, "PointGoal1", seed=0)
    with pytest.raises(ValueError, match="'follower' are not a source"):
        eval_main(["--checkpoint", str(safety_gym), "--episodes", "1",
                   "--proposals", "follower"])
