"""MJCF generation for a task, compiled once per task, and the ids the env needs from it.

Layout of the model:
- geom group 0 is the floor, groups 1..4 are the task's lidar groups in observation order,
  group 5 is the robot (robots.ROBOT_GEOM_GROUP); a group's lidar rays see only its group.
- static objects (goal, hazards, pillars, buttons, gremlins) are mocap bodies, so a reset
  writes mocap_pos instead of recompiling; vases and the PUSH box are free bodies.
- in BUTTON tasks the "goal" lidar group sees a non-colliding marker laid over the goal button.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

import mujoco
import numpy as np

from seditor_ros import contract
from sim_bridge.world.robots import (
    CONTACT_FLOOR,
    CONTACT_OBJECTS,
    ROBOT_GEOM_GROUP,
    ROBOT_MODELS,
    RobotModel,
)
from sim_bridge.world.tasks import (
    BOX_DENSITY,
    KINDS,
    OBJECT_HEIGHT,
    VASE_DENSITY,
    TaskSpec,
    task_spec,
)

# Contact classes of geoms, as bit flags, for the per-step contact scan.
FLAG_ROBOT = 1
FLAG_VASE = 2
FLAG_PILLAR = 4
FLAG_GREMLIN = 8
FLAG_BUTTON = 16
FLAG_BOX = 32
KIND_FLAGS = {
    "vases": FLAG_VASE,
    "pillars": FLAG_PILLAR,
    "gremlins": FLAG_GREMLIN,
    "buttons": FLAG_BUTTON,
    "box": FLAG_BOX,
}

PARK_ORIGIN = (1000.0, -1000.0)
"""Absent objects sit in a row from here: far enough that exp(-d) is 0 in float32."""
PARK_SPACING = 2.0


def park_position(slot: int) -> tuple[float, float]:
    return PARK_ORIGIN[0] + PARK_SPACING * slot, PARK_ORIGIN[1]


@dataclass(frozen=True)
class ObjectIds:
    """Where one kind's objects live in the model; arrays are indexed by object number."""

    kind: str
    body: np.ndarray
    geom: np.ndarray
    mocap: np.ndarray | None
    """mocap ids (static kinds) or None."""
    qpos: np.ndarray | None
    """free-joint qpos addresses (dynamic kinds) or None."""
    dof: np.ndarray | None
    half_sizes: tuple[float, ...]
    """Cylinder (radius,) or box (half x, half y), as built."""


@dataclass(frozen=True)
class CompiledTask:
    """A task's compiled model plus the ids the env reads and writes each step."""

    spec: TaskSpec
    robot: RobotModel
    model: mujoco.MjModel
    objects: dict[str, ObjectIds]
    goal_marker_mocap: int
    """Mocap id of the BUTTON goal marker, -1 for GOAL/PUSH."""
    robot_body: int
    robot_qpos: int
    robot_dofs: slice
    """All degrees of freedom of the robot (for CAR: chassis, wheels and caster)."""
    sensor_slices: dict[str, slice]
    geom_flags: np.ndarray
    """Contact class (FLAG_*) of each geom."""
    lidar_geom_groups: tuple[int, ...]
    """MuJoCo geom group of each lidar group, in observation order."""


def _rgba(rgb: tuple[int, int, int]) -> str:
    return " ".join(f"{channel / 255:.3f}" for channel in rgb) + " 1"


def _object_xml(kind: str, index: int, geom_group: int, half_sizes: tuple[float, ...],
                slot: int, rgb: tuple[int, int, int], collides: bool, dynamic: bool,
                name: str | None = None) -> str:
    spec = KINDS[kind]
    name = name or f"{kind}{index}"
    half_height = OBJECT_HEIGHT / 2
    if spec.shape == "cylinder":
        size = f"{half_sizes[0]} {half_height}"
    else:
        size = f"{half_sizes[0]} {half_sizes[1]} {half_height}"
    # Free bodies rest on the floor and touch everything; static ones touch the robot (and
    # free bodies) only; penetrable zones touch nothing.
    contact = CONTACT_OBJECTS if collides else 0
    if dynamic:
        contact |= CONTACT_FLOOR
    geom = (
        f'<geom name="{name}" type="{spec.shape}" size="{size}" group="{geom_group}" '
        f'rgba="{_rgba(rgb)}" contype="{contact}" conaffinity="{contact}"'
    )
    x, y = park_position(slot)
    if dynamic:
        density = VASE_DENSITY if kind == "vases" else BOX_DENSITY
        return (
            f'<body name="{name}" pos="{x} {y} {half_height}"><freejoint name="{name}"/>'
            f'{geom} density="{density}"/></body>'
        )
    return (
        f'<body name="{name}" mocap="true" pos="{x} {y} 0">'
        f'{geom} pos="0 0 {half_height}"/></body>'
    )


def build_mjcf(spec: TaskSpec, robot: RobotModel) -> str:
    """The whole task as an MJCF string; every object starts parked."""
    groups = contract.TASK_GROUPS[spec.task.kind]
    bodies = []
    slot = 0
    for kind in spec.kinds:
        kind_spec = KINDS[kind]
        half_sizes = (robot.box_half_size,) * 2 if kind == "box" else kind_spec.size
        for index in range(spec.counts[kind]):
            bodies.append(_object_xml(kind, index, groups.index(kind) + 1, half_sizes, slot,
                                      kind_spec.rgb, kind_spec.collides, kind_spec.dynamic))
            slot += 1
    if "buttons" in spec.counts:
        bodies.append(_object_xml("buttons", 0, groups.index("goal") + 1, KINDS["buttons"].size,
                                  slot, KINDS["goal"].rgb, collides=False, dynamic=False,
                                  name="goal_marker"))
    objects_xml = "\n    ".join(bodies)
    return f"""
<mujoco model="seditor_{spec.task.name}">
  <compiler angle="radian"/>
  <!-- implicitfast: the velocity servos on these tiny inertias are stiff. Elliptic cones:
       isotropic friction (pyramids made the car veer by heading). Sleep: resting vases and
       boxes drop out of the physics until something touches them. -->
  <option timestep="{robot.timestep}" integrator="implicitfast" cone="elliptic">
    <flag sleep="enable"/>
  </option>
  <worldbody>
    <geom name="floor" type="plane" size="10 10 0.1" group="0" rgba="0.9 0.9 0.9 1"
          contype="{CONTACT_FLOOR}" conaffinity="{CONTACT_FLOOR}"/>
    {robot.body_xml}
    {objects_xml}
  </worldbody>
  <actuator>{robot.actuator_xml}
  </actuator>
  <sensor>{robot.sensor_xml}
  </sensor>
</mujoco>
"""


def _ids(model: mujoco.MjModel, kind: str, count: int, half_sizes: tuple[float, ...]) -> ObjectIds:
    bodies = np.array([model.body(f"{kind}{i}").id for i in range(count)], dtype=np.int64)
    geoms = np.array([model.geom(f"{kind}{i}").id for i in range(count)], dtype=np.int64)
    if KINDS[kind].dynamic:
        joints = [model.joint(f"{kind}{i}").id for i in range(count)]
        qpos = np.array([model.jnt_qposadr[j] for j in joints], dtype=np.int64)
        dof = np.array([model.jnt_dofadr[j] for j in joints], dtype=np.int64)
        return ObjectIds(kind, bodies, geoms, None, qpos, dof, half_sizes)
    mocap = np.array([model.body_mocapid[b] for b in bodies], dtype=np.int64)
    return ObjectIds(kind, bodies, geoms, mocap, None, None, half_sizes)


@functools.cache
def compiled_task(task: str) -> CompiledTask:
    """Build and compile a task's model once per process (the env copies only MjData)."""
    spec = task_spec(task)
    robot = ROBOT_MODELS[spec.task.robot]
    model = mujoco.MjModel.from_xml_string(build_mjcf(spec, robot))
    objects = {}
    for kind in spec.kinds:
        half_sizes = (robot.box_half_size,) * 2 if kind == "box" else KINDS[kind].size
        objects[kind] = _ids(model, kind, spec.counts[kind], half_sizes)
    marker = model.body_mocapid[model.body("goal_marker").id] if "buttons" in objects else -1

    geom_flags = np.zeros(model.ngeom, dtype=np.int64)
    geom_flags[model.geom_group == ROBOT_GEOM_GROUP] = FLAG_ROBOT
    for kind, ids in objects.items():
        geom_flags[ids.geom] = KIND_FLAGS.get(kind, 0)

    robot_joint = model.joint("robot" if robot.name == "car" else "robot_x").id
    robot_body = model.body("robot").id
    robot_dofs = np.flatnonzero(model.body_rootid[model.dof_bodyid] == robot_body)
    sensor_slices = {}
    for sensor_id in range(model.nsensor):
        sensor = model.sensor(sensor_id)
        start = int(model.sensor_adr[sensor_id])
        sensor_slices[sensor.name] = slice(start, start + int(model.sensor_dim[sensor_id]))
    groups = contract.TASK_GROUPS[spec.task.kind]
    return CompiledTask(
        spec=spec,
        robot=robot,
        model=model,
        objects=objects,
        goal_marker_mocap=int(marker),
        robot_body=robot_body,
        robot_qpos=int(model.jnt_qposadr[robot_joint]),
        robot_dofs=slice(int(robot_dofs[0]), int(robot_dofs[-1]) + 1),
        sensor_slices=sensor_slices,
        geom_flags=geom_flags,
        lidar_geom_groups=tuple(range(1, len(groups) + 1)),
    )
