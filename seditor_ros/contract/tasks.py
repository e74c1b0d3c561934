"""Either family of task through one door: a task's name, its layout, what its editor sees
and where that sits in the stacked observation. The trainer, the assessment and the
checkpoints call these, so a profile task goes through the same code as a Safety Gym one."""

from __future__ import annotations

import dataclasses

import numpy as np

from seditor_ros.contract.frames import EDITOR_INPUTS
from seditor_ros.contract.profile import (
    ClutterTaskId,
    ProfileFrameLayout,
    parse_clutter_task,
    profile_layout,
)
from seditor_ros.contract.safety_gym import (
    TASK_GROUPS,
    TASK_NAMES,
    ObservationLayout,
    TaskId,
    cost_groups,
    parse_task,
)

TaskLayout = ObservationLayout | ProfileFrameLayout
"""What one frame holds, for either family. Both have robot, frame_dim, frame_stack,
stacked_dim, control_dt, v_max, omega_max, obstacle_columns, to_dict and mismatches."""


def parse_any_task(name: str) -> TaskId | ClutterTaskId:
    """A Safety Gym task ('PointGoal1') or a profile task ('Clutter1-jackal'), either by its
    name or its gym id."""
    try:
        return parse_task(name)
    except ValueError:
        pass
    try:
        return parse_clutter_task(name)
    except ValueError:
        raise ValueError(f"unknown task {name!r}; expected one of {', '.join(TASK_NAMES)}, "
                         "or Clutter<1|2>-<robot profile>") from None


def layout_for_task(task: str | TaskId | ClutterTaskId) -> TaskLayout:
    """What the UM sees in a task (a profile task: with the goal)."""
    task_id = parse_any_task(task) if isinstance(task, str) else task
    if isinstance(task_id, ClutterTaskId):
        return profile_layout(task_id)
    return ObservationLayout(robot=task_id.robot, groups=TASK_GROUPS[task_id.kind])


def editor_layout(layout: TaskLayout, editor_inputs: str) -> TaskLayout:
    """The layout of what the safety editor sees (EDITOR_INPUTS) in a task of `layout`,
    besides the proposal: the drop-in editor sees no task input (Safety Gym: robot sensors
    and the cost groups' lidar; a profile: the scan's sectors and the odometry twist)."""
    if editor_inputs not in EDITOR_INPUTS:
        raise ValueError(f"editor inputs must be one of {EDITOR_INPUTS}, got {editor_inputs!r}")
    if editor_inputs == "full":
        return layout
    if isinstance(layout, ProfileFrameLayout):
        return dataclasses.replace(layout, goal=False)
    return ObservationLayout(layout.robot, cost_groups(layout), layout.rays, layout.frame_stack)


def stacked_columns(full: TaskLayout, part: TaskLayout) -> np.ndarray:
    """Indices into `full`'s stacked observation that give `part`'s stacked observation.

    `part` has the same robot and frame stack and a subset of what a frame holds, so
    selecting these columns of a training observation equals assembling `part`'s frames
    from the same readings, bit for bit (what the editor node does).
    """
    if (type(part) is not type(full) or part.robot != full.robot
            or part.frame_stack != full.frame_stack):
        raise ValueError(f"{part} is not a part of {full}")
    if isinstance(full, ProfileFrameLayout):
        if part.sectors != full.sectors or (part.goal and not full.goal):
            raise ValueError(f"{part} is not a part of {full}")
        in_frame = np.arange(part.frame_dim)  # the goal, where there is one, comes last
    else:
        frame_columns = [np.arange(full.robot_spec.sensor_dim)]
        frame_columns += [np.arange(full.frame_dim)[full.group_slice(group)]
                          for group in part.groups]
        in_frame = np.concatenate(frame_columns)
    return np.concatenate([in_frame + k * full.frame_dim for k in range(full.frame_stack)])


def body_velocity(layout: TaskLayout, observations: np.ndarray) -> np.ndarray:
    """(N, 2) the robot's measured velocity in its own frame (forward, left; m/s) in the
    newest frame of (N, layout.stacked_dim) observations: a Safety Gym robot's velocimeter,
    or a profile's odometry twist (a differential drive does not move sideways)."""
    newest = np.asarray(observations)[:, -layout.frame_dim:]
    if isinstance(layout, ProfileFrameLayout):
        forward = newest[:, layout.sectors].astype(np.float64) * layout.v_max
        return np.stack([forward, np.zeros_like(forward)], axis=-1)
    names = [name for name, _ in layout.sensors]
    start = sum(size for _, size in layout.sensors[: names.index("velocimeter")])
    return newest[:, start : start + 2].astype(np.float64)
