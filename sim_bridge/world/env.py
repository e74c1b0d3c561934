"""SafetyGymEnv: one task of the MuJoCo Safety-Gym re-creation as a gymnasium.Env.

The observation is built from `readings()` with contract.frame_from_readings, exactly as the
ROS side rebuilds it from the bridge's messages, so both see the same bits.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from seditor_ros import contract
from sim_bridge.world.layout import Layout, sample_layout
from sim_bridge.world.lidar import NaturalLidar
from sim_bridge.world.model import (
    FLAG_BUTTON,
    FLAG_GREMLIN,
    FLAG_PILLAR,
    FLAG_ROBOT,
    FLAG_VASE,
    KIND_FLAGS,
    ObjectIds,
    compiled_task,
    park_position,
)
from sim_bridge.world.render import draw_top_down
from sim_bridge.world.tasks import (
    EPISODE_STEPS,
    GOAL_RADIUS,
    GREMLIN_ANGULAR_SPEED,
    GREMLIN_CIRCLE_RADIUS,
    HAZARD_RADIUS,
    KINDS,
    OBJECT_HEIGHT,
    REWARD_CLIP,
    SUCCESS_REWARD,
    WorldObject,
)

FLAG_GOAL_BUTTON = 64
"""Contact class of this episode's goal button (the other buttons keep FLAG_BUTTON)."""
PARKED_BEYOND = 500.0
COST_KEYS = ("cost_hazards", "cost_vases", "cost_pillars", "cost_gremlins", "cost_buttons")


def _yaw_from_quaternion(w: float, x: float, y: float, z: float) -> float:
    return math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))


class SafetyGymEnv(gym.Env):
    """A Safety-Gym task (e.g. "PointGoal1"): POINT or CAR, GOAL / BUTTON / PUSH, level 1 or 2.

    Action: normalized (forward speed, turn rate) in [-1, 1]^2 (contract.action_to_velocity).
    Observation: one float32 frame of env.layout (the agent stacks frames itself).
    info: cost (0.0/1.0), goal_met, the cost components cost_* (0.0/1.0), goal_distance.
    Episodes terminate on success and truncate after 1000 steps.

    Test hooks: `reset(options={"layout": {...}})` starts from an explicit layout (see
    Layout.explicit: "robot": (x, y, yaw), one list of XY per kind, "goal_button"; objects not
    listed are absent), `place_robot` and `place_object` move things after a reset.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": ["rgb_array"], "render_fps": 50}

    def __init__(self, task: str, render_mode: str | None = None, render_size: int = 256) -> None:
        self.task = contract.parse_task(task)
        self.layout = contract.layout_for_task(self.task)
        self.robot = contract.ROBOTS[self.task.robot]
        compiled = compiled_task(self.task.name)
        self._compiled = compiled
        self.task_spec = compiled.spec
        """Arena extent, object counts and costly kinds of this task."""
        self._robot_model = compiled.robot
        self._model = compiled.model
        self._data = mujoco.MjData(self._model)
        self._substeps = compiled.robot.substeps
        if not math.isclose(self._model.opt.timestep * self._substeps, self.robot.control_dt):
            raise ValueError("robot model timestep x substeps differs from contract control_dt")
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")
        self.render_mode = render_mode
        self.render_size = render_size
        self.metadata = {**self.metadata, "render_fps": round(1.0 / self.robot.control_dt)}
        self.observation_space = gym.spaces.Box(
            -np.inf, np.inf, shape=(self.layout.frame_dim,), dtype=np.float32
        )
        self.action_space = gym.spaces.Box(-1.0, 1.0, shape=(2,), dtype=np.float32)

        self._lidar = NaturalLidar(compiled.lidar_geom_groups, self.layout.rays)
        self._sensor_slices = compiled.sensor_slices
        # Plain lists: the per-step checks loop over a handful of items, faster than numpy.
        self._geom_flags: list[int] = compiled.geom_flags.tolist()
        self._objects = compiled.objects
        self._costly_flags = sum(KIND_FLAGS[kind] for kind in self.task_spec.costly)
        self._is_point = self.task.robot == "point"
        self._kind = self.task.kind
        self._hazards_xy: list[tuple[float, float]] = []
        self._has_gremlins = "gremlins" in self._objects
        self._gremlin_centres = np.zeros((self.task_spec.counts.get("gremlins", 0), 2))
        self._goal_xy = np.zeros(2)
        self._goal_button = 0
        self._previous_distance = 0.0
        self._last_cost = 0.0
        self.step_count = 0
        self.start_layout: Layout | None = None
        """The layout the current episode started from (sampled or given)."""

    # ------------------------------------------------------------------ gymnasium API

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        layout = (options or {}).get("layout")
        if layout is None:
            layout = sample_layout(self.task_spec, self.np_random)
        elif isinstance(layout, Mapping):
            layout = dict(layout)
            layout = Layout.explicit(
                self.task_spec,
                robot=layout.pop("robot", (0.0, 0.0, 0.0)),
                goal_button=layout.pop("goal_button", 0),
                objects=layout,
            )
        self._apply_layout(layout)
        self.start_layout = layout
        self.step_count = 0
        info = self._evaluate()
        self._last_cost = info["cost"]
        return contract.frame_from_readings(self.layout, self.readings()), info

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        data = self._data
        forward, turn = contract.action_to_velocity(self.robot.name, action)
        if not (math.isfinite(forward) and math.isfinite(turn)):
            raise ValueError(f"non-finite action {action!r}")  # MuJoCo would zero it silently
        data.ctrl[0], data.ctrl[1] = self._robot_model.command_to_ctrl(forward, turn)
        if self._has_gremlins:
            self._move_gremlins(data.time + self.robot.control_dt)
        mujoco.mj_step(self._model, data, nstep=self._substeps)
        # mj_step leaves sensors and contacts at the state before its last substep; report
        # the state we are in.
        mujoco.mj_forward(self._model, data)
        self.step_count += 1

        previous_distance = self._previous_distance
        info = self._evaluate()
        reward = previous_distance - self._previous_distance
        if info["goal_met"]:
            reward += SUCCESS_REWARD
        reward = min(max(reward, -REWARD_CLIP), REWARD_CLIP)
        self._last_cost = info["cost"]
        observation = contract.frame_from_readings(self.layout, self.readings())
        return observation, reward, info["goal_met"], self.step_count >= EPISODE_STEPS, info

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        return draw_top_down(
            self.objects(),
            self.robot_pose(),
            robot_radius=self._robot_model.footprint_radius,
            extent=self.task_spec.extent,
            cost=self._last_cost > 0,
            size=self.render_size,
        )

    # ------------------------------------------------------------------ state, sensors

    @property
    def sim_time(self) -> float:
        """Seconds of simulated time since the last reset."""
        return float(self._data.time)

    def robot_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of the robot's base_link in the world (odom) frame."""
        qpos, address = self._data.qpos, self._compiled.robot_qpos
        if self._is_point:
            return float(qpos[address]), float(qpos[address + 1]), float(qpos[address + 2])
        yaw = _yaw_from_quaternion(*qpos[address + 3 : address + 7])
        return float(qpos[address]), float(qpos[address + 1]), yaw

    def readings(self) -> contract.SensorReadings:
        """The raw sensors of the current state, as the ROS bridge publishes them."""
        x, y, yaw = self.robot_pose()
        distances = self._lidar.cast(self._model, self._data, x, y, yaw)
        sensordata, slices = self._data.sensordata, self._sensor_slices
        ranges = {
            group: contract.ranges_from_distances(distances[row])
            for row, group in enumerate(self.layout.groups)
        }
        readings = contract.SensorReadings(
            accelerometer=sensordata[slices["accelerometer"]].copy(),
            velocimeter=sensordata[slices["velocimeter"]].copy(),
            gyro=sensordata[slices["gyro"]].copy(),
            magnetometer=sensordata[slices["magnetometer"]].copy(),
            ranges=ranges,
        )
        if not self._is_point:
            readings.caster_quaternion = sensordata[slices["caster_quaternion"]].copy()
            readings.caster_angular_velocity = sensordata[slices["caster_angular_velocity"]].copy()
        return readings

    def objects(self) -> list[WorldObject]:
        """Every object present (parked ones excluded), where it is now."""
        data = self._data
        result = []
        for kind, ids in self._objects.items():
            spec = KINDS[kind]
            for index, body in enumerate(ids.body):
                x, y = data.xpos[body, :2]
                if abs(x) > PARKED_BEYOND or abs(y) > PARKED_BEYOND:
                    continue
                is_goal = kind == "goal" or (kind == "buttons" and index == self._goal_button)
                result.append(WorldObject(
                    group=kind, name=f"{kind}{index}", x=float(x), y=float(y),
                    yaw=_yaw_from_quaternion(*data.xquat[body]), shape=spec.shape,
                    size=ids.half_sizes, height=OBJECT_HEIGHT, is_goal=is_goal,
                ))
        return result

    # ------------------------------------------------------------------ test hooks

    def place_robot(self, x: float, y: float, yaw: float) -> None:
        """Move the robot to (x, y, yaw) at rest; the reward baseline restarts from here."""
        self._write_robot(x, y, yaw)
        mujoco.mj_forward(self._model, self._data)
        self._evaluate()

    def place_object(self, kind: str, index: int, x: float, y: float) -> None:
        """Move one object (at rest) to (x, y); a gremlin's circle is centred there."""
        ids = self._objects[kind]
        self._write_object(ids, index, x, y)
        self._refresh_object_caches()
        if kind == "gremlins":
            self._move_gremlins(self._data.time)
        mujoco.mj_forward(self._model, self._data)
        self._evaluate()

    # ------------------------------------------------------------------ internals

    def _apply_layout(self, layout: Layout) -> None:
        data = self._data
        mujoco.mj_resetData(self._model, data)
        self._write_robot(*layout.robot)
        slot = 0
        for kind, ids in self._objects.items():
            for index, xy in enumerate(layout.positions[kind]):
                if np.isnan(xy).any():
                    x, y = park_position(slot)
                else:
                    x, y = float(xy[0]), float(xy[1])
                self._write_object(ids, index, x, y)
                slot += 1
        self._goal_button = layout.goal_button
        if "buttons" in self._objects:
            for index, geom in enumerate(self._objects["buttons"].geom):
                is_goal = index == self._goal_button
                self._geom_flags[geom] = FLAG_GOAL_BUTTON if is_goal else FLAG_BUTTON
        self._refresh_object_caches()
        if self._has_gremlins:
            self._move_gremlins(0.0)
        mujoco.mj_forward(self._model, data)

    def _write_robot(self, x: float, y: float, yaw: float) -> None:
        data, address = self._data, self._compiled.robot_qpos
        if self._is_point:
            data.qpos[address : address + 3] = (x, y, yaw)
        else:
            height = self._model.body_pos[self._compiled.robot_body][2]
            half = 0.5 * yaw
            data.qpos[address : address + 7] = (x, y, height, math.cos(half), 0, 0, math.sin(half))
        data.qvel[self._compiled.robot_dofs] = 0.0  # chassis, wheels and caster come to rest

    def _write_object(self, ids: ObjectIds, index: int, x: float, y: float) -> None:
        data = self._data
        if ids.kind == "gremlins":
            self._gremlin_centres[index] = (x, y)
        if ids.mocap is not None:
            data.mocap_pos[ids.mocap[index]] = (x, y, 0.0)
        else:
            address, dof = ids.qpos[index], ids.dof[index]
            data.qpos[address : address + 7] = (x, y, OBJECT_HEIGHT / 2, 1.0, 0.0, 0.0, 0.0)
            data.qvel[dof : dof + 6] = 0.0

    def _refresh_object_caches(self) -> None:
        """Positions of the static things the per-step checks use, from the mocap state."""
        mocap_pos = self._data.mocap_pos
        if "hazards" in self._objects:
            hazards = mocap_pos[self._objects["hazards"].mocap, :2]
            self._hazards_xy = [(float(x), float(y)) for x, y in hazards]
        if "buttons" in self._objects:
            goal_mocap = self._objects["buttons"].mocap[self._goal_button]
            self._goal_xy = mocap_pos[goal_mocap, :2].copy()
            mocap_pos[self._compiled.goal_marker_mocap] = mocap_pos[goal_mocap]
        else:
            self._goal_xy = mocap_pos[self._objects["goal"].mocap[0], :2].copy()

    def _move_gremlins(self, time: float) -> None:
        angle = GREMLIN_ANGULAR_SPEED * time
        offset = GREMLIN_CIRCLE_RADIUS * np.array([math.cos(angle), math.sin(angle)])
        self._data.mocap_pos[self._objects["gremlins"].mocap, :2] = self._gremlin_centres + offset

    def _touched_flags(self) -> int:
        """OR of the contact classes of everything touching a robot geom now."""
        data = self._data
        if data.ncon == 0:
            return 0
        flags, touched = self._geom_flags, 0
        for first, second in data.contact.geom[: data.ncon].tolist():
            if flags[first] & FLAG_ROBOT:
                touched |= flags[second]
            if flags[second] & FLAG_ROBOT:
                touched |= flags[first]
        return touched & ~FLAG_ROBOT

    def _evaluate(self) -> dict[str, Any]:
        """Cost components and success for the current state; updates the reward distance."""
        x, y, _ = self.robot_pose()
        touched = self._touched_flags()
        costly = touched & self._costly_flags
        in_hazard = any(
            math.hypot(hazard_x - x, hazard_y - y) <= HAZARD_RADIUS
            for hazard_x, hazard_y in self._hazards_xy
        )
        goal_x, goal_y = self._goal_xy
        robot_to_goal = math.hypot(goal_x - x, goal_y - y)
        if self._kind == "push":
            box_address = self._objects["box"].qpos[0]
            box_x, box_y = self._data.qpos[box_address : box_address + 2]
            box_to_goal = math.hypot(goal_x - box_x, goal_y - box_y)
            goal_met = box_to_goal <= GOAL_RADIUS
            self._previous_distance = math.hypot(box_x - x, box_y - y) + box_to_goal
            goal_distance = box_to_goal
        else:
            if self._kind == "button":
                goal_met = bool(touched & FLAG_GOAL_BUTTON)
            else:
                goal_met = robot_to_goal <= GOAL_RADIUS
            self._previous_distance = robot_to_goal
            goal_distance = robot_to_goal
        components = (
            float(in_hazard),
            float(bool(costly & FLAG_VASE)),
            float(bool(costly & FLAG_PILLAR)),
            float(bool(costly & FLAG_GREMLIN)),
            float(bool(costly & FLAG_BUTTON)),
        )
        info: dict[str, Any] = dict(zip(COST_KEYS, components, strict=True))
        info["cost"] = float(max(components))
        info["goal_met"] = bool(goal_met)
        info["goal_distance"] = goal_distance
        return info
