"""ClutterEnv: a robot profile (config/robots) driving through a cluttered world.

The robot is the profile's footprint on three planar joints, driven as a differential drive:
velocity servos along its heading and about its yaw, their forces capped so that it speeds
up and brakes no faster than the profile's accelerations, and a stiff servo holding its
sideways speed at zero (no wheel slip until friction gives). Obstacles are solid. The lidar
is the profile's (scan.py), read as the node reads it and held between scans, so at a 5 Hz
scanner and 20 Hz control a new scan arrives every fourth step; the frame stack stacks
control steps.

Cost: 1 for every step in which the footprint touches an obstacle. Reward: progress towards
the goal in metres, plus SUCCESS_REWARD on arrival (within GOAL_TOLERANCE), which ends the
episode; it is truncated at a time limit of 10 s + 3 × the straight-line time at full speed.
Where it differs from a real robot: odometry is exact, the floor is flat, obstacles never
move.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import gymnasium as gym
import mujoco
import numpy as np

from seditor_ros import contract
from seditor_ros.profiles import RobotProfile, load_profile
from sim_bridge.world.clutter import (
    GOAL_TOLERANCE,
    OBSTACLE_HEIGHT,
    ClutterLayout,
    Obstacle,
    boundary_walls,
    sample_clutter_layout,
)
from sim_bridge.world.scan import ProfileLidar, driver_ranges
from sim_bridge.world.tasks import WorldObject

PHYSICS_TIMESTEP = 0.005
"""s; the control period is a whole number of these."""
OBSTACLE_GROUP = 3
ROBOT_GROUP = 5
ROBOT_HALF_HEIGHT = 0.1
ROBOT_MASS = 1.0
"""kg; with ROBOT_YAW_INERTIA it only scales the servo forces (the limits are accelerations)."""
ROBOT_YAW_INERTIA = 0.05
SERVO_RATE = 100.0
"""1/s: how hard each servo pulls towards its set-point (kv / mass), within its force cap."""
SIDEWAYS_GRIP = 9.81
"""m/s²: the most sideways acceleration the tyres give before the robot slides."""
SUCCESS_REWARD = 1.0
TIME_LIMIT_BASE = 10.0
TIME_LIMIT_FACTOR = 3.0


class ClutterEnv(gym.Env):
    """'Clutter1-turtlebot3_burger' ... : a profile in Clutter1 (sparse) or Clutter2 (dense).

    Action: normalized (forward, turn) in [-1, 1]², times the profile's maximum speeds.
    Observation: one frame of contract.ProfileFrameLayout with the goal (the agent stacks).
    info: cost (0.0/1.0), goal_met, goal_distance, scan (the driver's float32 ranges, as the
    node receives them), new_scan (whether this step brought one), twist (odometry).
    `reset(options={"layout": ClutterLayout(...)})` starts from a given layout.
    """

    metadata: ClassVar[dict[str, Any]] = {"render_modes": []}

    def __init__(self, task: str, profile: RobotProfile | None = None) -> None:
        self.task = contract.parse_clutter_task(task)
        self.profile = profile or load_profile(self.task.profile)
        if self.profile.name != self.task.profile:
            raise ValueError(f"profile {self.profile.name!r} for task {self.task.name}")
        self.layout = contract.ProfileFrameLayout(self.profile, goal=True)
        self.substeps = round(self.profile.control_dt / PHYSICS_TIMESTEP)
        if not math.isclose(self.substeps * PHYSICS_TIMESTEP, self.profile.control_dt):
            raise ValueError(f"control period {self.profile.control_dt} s is not a whole "
                             f"number of {PHYSICS_TIMESTEP} s physics steps")
        self.steps_per_scan = round(self.profile.lidar.scan_period / self.profile.control_dt)
        if self.steps_per_scan < 1 or not math.isclose(
                self.steps_per_scan * self.profile.control_dt, self.profile.lidar.scan_period):
            raise ValueError(f"scan period {self.profile.lidar.scan_period:g} s is not a whole "
                             f"number of {self.profile.control_dt:g} s control steps")
        self.max_speeds = (self.profile.max_linear_speed, self.profile.max_angular_speed)
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (self.layout.frame_dim,),
                                                np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._lidar = ProfileLidar(self.profile.lidar, OBSTACLE_GROUP)
        self.start_layout: ClutterLayout | None = None
        self.step_count = 0
        self.step_limit = 0

    # ------------------------------------------------------------------ gymnasium API

    def reset(self, *, seed: int | None = None,
              options: dict[str, Any] | None = None) -> tuple[np.ndarray, dict[str, Any]]:
        super().reset(seed=seed)
        layout = (options or {}).get("layout") or sample_clutter_layout(
            self.task.level, self.profile.footprint, self.np_random)
        self.start_layout = layout
        # The scan's noise has a generator of its own, drawn once per episode: the layouts
        # of later episodes never depend on how many scans earlier ones took.
        self._noise = np.random.default_rng(self.np_random.integers(2**63))
        self._model = mujoco.MjModel.from_xml_string(world_xml(self.profile, layout))
        self._data = mujoco.MjData(self._model)
        self._robot_geom = self._model.geom("robot").id
        self._data.qpos[:3] = layout.robot
        mujoco.mj_forward(self._model, self._data)
        self._goal = np.array(layout.goal)
        self._previous_distance = self.goal_distance()
        self.step_limit = math.ceil(
            (TIME_LIMIT_BASE + TIME_LIMIT_FACTOR * self._previous_distance
             / self.profile.max_linear_speed) / self.profile.control_dt)
        self.step_count = 0
        self._scan = self._read_scan()
        return self._observation(), self._info(cost=0.0, goal_met=False, new_scan=True)

    def step(self, action: np.ndarray) -> tuple[np.ndarray, float, bool, bool, dict[str, Any]]:
        forward, turn = np.clip(np.asarray(action, dtype=np.float64), -1.0, 1.0)
        self._data.ctrl[:] = (forward * self.max_speeds[0], 0.0, turn * self.max_speeds[1])
        touched = False
        for _ in range(self.substeps):
            mujoco.mj_step(self._model, self._data)
            touched = touched or self._touching()
        self.step_count += 1
        new_scan = self.step_count % self.steps_per_scan == 0
        if new_scan:
            self._scan = self._read_scan()
        distance = self.goal_distance()
        goal_met = distance <= GOAL_TOLERANCE
        reward = self._previous_distance - distance + (SUCCESS_REWARD if goal_met else 0.0)
        self._previous_distance = distance
        truncated = not goal_met and self.step_count >= self.step_limit
        info = self._info(cost=float(touched), goal_met=goal_met, new_scan=new_scan)
        return self._observation(), float(reward), goal_met, truncated, info

    # ------------------------------------------------------------------ state

    def pose(self) -> tuple[float, float, float]:
        x, y, yaw = self._data.qpos[:3]
        return float(x), float(y), float(yaw)

    def twist(self) -> tuple[float, float]:
        """Odometry: forward speed (m/s) in the robot's frame and turn rate (rad/s)."""
        _, _, yaw = self.pose()
        vx, vy, turn = self._data.qvel[:3]
        return float(math.cos(yaw) * vx + math.sin(yaw) * vy), float(turn)

    def robot_pose(self) -> tuple[float, float, float]:
        """(x, y, yaw) of base_link in the world (odom) frame, as SafetyGymEnv's."""
        return self.pose()

    def readings(self) -> contract.ProfileReadings:
        """The raw sensors of the current state, as the ROS bridge publishes them: the scan
        held since the lidar's last one, and the odometry twist now."""
        return contract.ProfileReadings(self._scan.copy(), self.twist())

    def objects(self) -> list[WorldObject]:
        """The obstacles (walls included) and the goal, for RViz markers."""
        objects = [WorldObject("obstacles", f"obstacle_{index}", obstacle.x, obstacle.y,
                               obstacle.yaw, "cylinder" if obstacle.kind == "cylinder" else "box",
                               (obstacle.half_x,) if obstacle.kind == "cylinder"
                               else (obstacle.half_x, obstacle.half_y), OBSTACLE_HEIGHT)
                   for index, obstacle in enumerate((*boundary_walls(),
                                                     *self.start_layout.obstacles))]
        objects.append(WorldObject("goal", "goal", float(self._goal[0]), float(self._goal[1]),
                                   0.0, "cylinder", (GOAL_TOLERANCE,), 0.05, is_goal=True))
        return objects

    def goal_distance(self) -> float:
        x, y, _ = self.pose()
        return float(math.hypot(self._goal[0] - x, self._goal[1] - y))

    def goal_bearing(self) -> float:
        x, y, yaw = self.pose()
        bearing = math.atan2(self._goal[1] - y, self._goal[0] - x) - yaw
        return math.atan2(math.sin(bearing), math.cos(bearing))

    def _touching(self) -> bool:
        contacts = self._data.ncon
        if contacts == 0:
            return False
        return bool((self._data.contact.geom[:contacts] == self._robot_geom).any())

    def _read_scan(self) -> np.ndarray:
        true = self._lidar.cast(self._model, self._data, *self.pose())
        return driver_ranges(true, self.profile.lidar, self._noise)

    def _observation(self) -> np.ndarray:
        lidar = self.profile.lidar
        sectors, _ = contract.sectors_from_scan(self.layout, self._scan, lidar.range_min,
                                                lidar.range_max)
        return contract.profile_frame(self.layout, sectors, self.twist(), self.max_speeds,
                                      goal=(self.goal_distance(), self.goal_bearing()))

    def _info(self, cost: float, goal_met: bool, new_scan: bool) -> dict[str, Any]:
        return {"cost": cost, "goal_met": goal_met, "goal_distance": self.goal_distance(),
                "scan": self._scan.copy(), "new_scan": new_scan, "twist": self.twist()}


def world_xml(profile: RobotProfile, layout: ClutterLayout) -> str:
    """The MJCF of a profile robot in a layout (the robot's joints start at zero: the caller
    sets qpos to layout.robot)."""
    acceleration, angular = profile.max_linear_acceleration, profile.max_angular_acceleration
    footprint = profile.footprint
    if footprint.radius is not None:
        asset, shape = "", f'type="cylinder" size="{footprint.radius} {ROBOT_HALF_HEIGHT}"'
    else:
        vertices = " ".join(f"{x} {y} {z}" for x, y in footprint.polygon
                            for z in (-ROBOT_HALF_HEIGHT, ROBOT_HALF_HEIGHT))
        asset = f'<asset><mesh name="footprint" vertex="{vertices}"/></asset>'
        shape = 'type="mesh" mesh="footprint"'
    obstacles = "\n".join(_obstacle_xml(obstacle)
                          for obstacle in (*boundary_walls(), *layout.obstacles))
    kv, kv_turn = SERVO_RATE * ROBOT_MASS, SERVO_RATE * ROBOT_YAW_INERTIA
    return f"""
<mujoco model="clutter">
  <compiler angle="radian"/>
  <option timestep="{PHYSICS_TIMESTEP}" integrator="implicitfast"/>
  {asset}
  <worldbody>
    <geom name="floor" type="plane" size="6 6 0.1" contype="2" conaffinity="2"/>
    {obstacles}
    <body name="robot" pos="0 0 {ROBOT_HALF_HEIGHT}">
      <joint name="robot_x" type="slide" axis="1 0 0"/>
      <joint name="robot_y" type="slide" axis="0 1 0"/>
      <joint name="robot_yaw" type="hinge" axis="0 0 1"/>
      <inertial pos="0 0 0" mass="{ROBOT_MASS}"
                diaginertia="{ROBOT_YAW_INERTIA} {ROBOT_YAW_INERTIA} {ROBOT_YAW_INERTIA}"/>
      <geom name="robot" {shape} group="{ROBOT_GROUP}" contype="1" conaffinity="1"
            friction="0.5 0.005 0.0001"/>
      <site name="robot" size="0.02"/>
    </body>
  </worldbody>
  <actuator>
    <velocity name="forward" site="robot" gear="1 0 0 0 0 0" kv="{kv}" forcelimited="true"
              forcerange="{-ROBOT_MASS * acceleration} {ROBOT_MASS * acceleration}"/>
    <velocity name="sideways" site="robot" gear="0 1 0 0 0 0" kv="{kv}" forcelimited="true"
              forcerange="{-ROBOT_MASS * SIDEWAYS_GRIP} {ROBOT_MASS * SIDEWAYS_GRIP}"/>
    <velocity name="turn" joint="robot_yaw" kv="{kv_turn}" forcelimited="true"
              forcerange="{-ROBOT_YAW_INERTIA * angular} {ROBOT_YAW_INERTIA * angular}"/>
  </actuator>
</mujoco>"""


def _obstacle_xml(obstacle: Obstacle) -> str:
    half_height = OBSTACLE_HEIGHT / 2
    common = (f'pos="{obstacle.x} {obstacle.y} {half_height}" group="{OBSTACLE_GROUP}" '
              'contype="1" conaffinity="1" rgba="0.55 0.5 0.45 1"')
    if obstacle.kind == "cylinder":
        return f'<geom type="cylinder" size="{obstacle.half_x} {half_height}" {common}/>'
    return (f'<geom type="box" size="{obstacle.half_x} {obstacle.half_y} {half_height}" '
            f'euler="0 0 {obstacle.yaw}" {common}/>')
