"""Policy inference and checkpoints (torch, safetensors, the contract; never rclpy)."""

from seditor_ros.policy.checkpoint import FORMAT_VERSION, CheckpointError, CheckpointMetadata
from seditor_ros.policy.inference import ShieldPolicy, save_initial_checkpoint

__all__ = [
    "FORMAT_VERSION", "CheckpointError", "CheckpointMetadata", "ShieldPolicy",
    "save_initial_checkpoint",
]
