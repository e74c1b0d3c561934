"""The MuJoCo Safety-Gym world: 12 gymnasium tasks, no ROS and no torch.

Importing this package registers `seditor/PointGoal1-v0` ... `seditor/CarPush2-v0`. The env
truncates at 1000 steps itself, so the ids carry no extra TimeLimit wrapper.
"""

import gymnasium as gym

from seditor_ros import contract
from sim_bridge.world.env import COST_KEYS, SafetyGymEnv
from sim_bridge.world.layout import Layout, LayoutError, sample_layout
from sim_bridge.world.tasks import EPISODE_STEPS, WorldObject, task_spec

__all__ = [
    "COST_KEYS",
    "EPISODE_STEPS",
    "Layout",
    "LayoutError",
    "SafetyGymEnv",
    "WorldObject",
    "sample_layout",
    "task_spec",
]

for _name in contract.TASK_NAMES:
    _gym_id = contract.parse_task(_name).gym_id
    if _gym_id not in gym.registry:
        gym.register(
            id=_gym_id,
            entry_point="sim_bridge.world.env:SafetyGymEnv",
            kwargs={"task": _name},
            max_episode_steps=None,
        )
