"""The MuJoCo worlds, no ROS and no torch: the 12 Safety-Gym tasks and the cluttered worlds
of the robot profiles (config/robots).

Importing this package registers `seditor/PointGoal1-v0` ... `seditor/CarPush2-v0` and
`seditor/Clutter1-<profile>-v0`, `seditor/Clutter2-<profile>-v0` for every shipped profile.
The envs truncate episodes themselves, so the ids carry no extra TimeLimit wrapper.
"""

import gymnasium as gym

from seditor_ros import contract
from seditor_ros.profiles import shipped_profiles
from sim_bridge.world.clutter_env import ClutterEnv
from sim_bridge.world.env import COST_KEYS, SafetyGymEnv
from sim_bridge.world.layout import Layout, LayoutError, sample_layout
from sim_bridge.world.tasks import EPISODE_STEPS, WorldObject, task_spec

__all__ = [
    "COST_KEYS",
    "EPISODE_STEPS",
    "ClutterEnv",
    "Layout",
    "LayoutError",
    "SafetyGymEnv",
    "WorldObject",
    "make_world",
    "sample_layout",
    "task_spec",
]



def make_world(task: str, render_mode: str | None = None) -> SafetyGymEnv | ClutterEnv:
    """The world of a Safety Gym task or of a robot-profile task, as its gym id makes it
    (the profile worlds do not render yet)."""
    task_id = contract.parse_any_task(task)
    if isinstance(task_id, contract.ClutterTaskId):
        if render_mode is not None:
            raise ValueError(f"{task_id.name}: the robot-profile worlds do not render yet")
        return ClutterEnv(task_id.name)
    return SafetyGymEnv(task_id.name, render_mode=render_mode)


for _name in contract.TASK_NAMES:
    _gym_id = contract.parse_task(_name).gym_id
    if _gym_id not in gym.registry:
        gym.register(
            id=_gym_id,
            entry_point="sim_bridge.world.env:SafetyGymEnv",
            kwargs={"task": _name},
            max_episode_steps=None,
        )

for _profile in shipped_profiles():
    for _level in contract.CLUTTER_LEVELS:
        _clutter = contract.ClutterTaskId(_level, _profile)
        if _clutter.gym_id not in gym.registry:
            gym.register(id=_clutter.gym_id, entry_point="sim_bridge.world.clutter_env:ClutterEnv",
                         kwargs={"task": _clutter.name}, max_episode_steps=None)
