"""Full trainer state (nested dicts of tensors, numbers and strings, e.g. optimiser state
dicts) <-> one safetensors file: tensors by path name, the rest as JSON. Never pickle."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from seditor_ros.policy.checkpoint import FORMAT_VERSION, load_raw_checkpoint, save_raw_checkpoint

_TENSOR, _DICT = "__tensor__", "__dict__"


def flatten(tree: Any, tensors: dict[str, torch.Tensor], path: str = "") -> Any:
    """Move every tensor of `tree` into `tensors` (keyed by its path); return the JSON rest.

    Dicts keep their key types (optimiser state is keyed by int), tuples become lists.
    """
    if isinstance(tree, torch.Tensor | np.ndarray):
        tensors[path] = torch.as_tensor(tree).detach().clone()
        return {_TENSOR: path}
    if isinstance(tree, dict):
        items = tree.items()
        return {_DICT: [[key, flatten(value, tensors, f"{path}/{key}")] for key, value in items]}
    if isinstance(tree, list | tuple):
        return [flatten(value, tensors, f"{path}/{index}") for index, value in enumerate(tree)]
    return tree


def unflatten(skeleton: Any, tensors: dict[str, torch.Tensor]) -> Any:
    if isinstance(skeleton, dict) and _TENSOR in skeleton:
        return tensors[skeleton[_TENSOR]]
    if isinstance(skeleton, dict):
        return {key: unflatten(value, tensors) for key, value in skeleton[_DICT]}
    if isinstance(skeleton, list):
        return [unflatten(value, tensors) for value in skeleton]
    return skeleton


def save_state(path: str | Path, state: dict[str, Any]) -> None:
    tensors: dict[str, torch.Tensor] = {}
    skeleton = flatten(state, tensors)
    save_raw_checkpoint(path, tensors, {"format_version": FORMAT_VERSION,
                                        "kind": "trainer_state", "tree": skeleton})


def load_state(path: str | Path) -> dict[str, Any]:
    tensors, metadata = load_raw_checkpoint(path, required=("tree",))
    return unflatten(metadata["tree"], tensors)
