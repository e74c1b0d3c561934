"""ShieldPolicy: the object the ROS nodes use to run a checkpoint (UM proposal, SE edit)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from seditor_ros import contract
from seditor_ros.policy.checkpoint import (
    CheckpointError,
    CheckpointMetadata,
    load_checkpoint,
    load_modules,
    policy_metadata,
    save_checkpoint,
)
from seditor_ros.policy.networks import (
    ACTION_DIM,
    BetaPolicy,
    EditGate,
    algorithm_spec,
    build_network,
    checked_gate_threshold,
    edit_action,
    gated,
    network_specs,
)


class ShieldPolicy:
    """Deterministic (mode-of-Beta) inference for a UM + SE checkpoint or a single policy.

    `propose` runs UM (or the single policy) on the stacked float32 observation of `layout`
    (contract.FrameStack output); `edit` runs SE on the stacked observation of
    `editor_layout` (what the checkpoint's editor sees: without the goal for a drop-in
    editor) and the proposal; `act` takes full observations and picks SE's columns itself.
    The caller decides torch's thread count (one thread is fastest for a single edit).
    """

    def __init__(
        self,
        proposer: BetaPolicy,
        editor: BetaPolicy | None,
        layout: contract.ObservationLayout,
        metadata: CheckpointMetadata,
        gate: EditGate | None = None,
    ) -> None:
        self.proposer = proposer.eval()
        self.editor = editor.eval() if editor is not None else None
        self.gate = gate.eval() if gate is not None else None
        """Drop-in editors: SE's edit applies only where the gate opens."""
        self.gate_threshold = metadata.effective_gate_threshold
        self.layout = layout
        self.metadata = metadata
        self.editor_inputs = metadata.effective_editor_inputs
        self.editor_layout = contract.editor_layout(layout, self.editor_inputs)
        self.editor_columns = torch.from_numpy(contract.stacked_columns(layout, self.editor_layout))
        self.overwrite = metadata.edit_function == "overwrite"
        # Preallocated inputs: the hot path copies into these instead of allocating.
        self._observation = torch.zeros(1, layout.stacked_dim)
        self._editor_input = torch.zeros(1, self.editor_layout.stacked_dim + ACTION_DIM)

    @property
    def has_editor(self) -> bool:
        return self.editor is not None

    @property
    def gate_threshold(self) -> float:
        """P(unsafe) above which the gate opens: the checkpoint's, or set by the caller."""
        return self._gate_threshold

    @gate_threshold.setter
    def gate_threshold(self, threshold: float) -> None:
        self._gate_threshold = checked_gate_threshold(threshold)

    @classmethod
    def load(
        cls,
        path: str | Path,
        layout: contract.ObservationLayout | None = None,
        require_editor: bool = False,
    ) -> ShieldPolicy:
        """Load a checkpoint, refusing it (CheckpointError naming every mismatch) as the
        nodes do: its layout or robot differs from `layout` (default: this contract's
        layout of the checkpoint's own task, so a file of an older layout version is
        refused everywhere), its gate threshold is not in (0, 1), or it has no SE half
        while `require_editor`."""
        tensors, metadata = load_checkpoint(path)
        return cls.from_checkpoint(path, tensors, metadata, layout, require_editor)

    @classmethod
    def from_checkpoint(
        cls,
        source: str | Path,
        tensors: dict[str, torch.Tensor],
        metadata: CheckpointMetadata,
        layout: contract.ObservationLayout | None = None,
        require_editor: bool = False,
    ) -> ShieldPolicy:
        """The policy of a checkpoint's tensors and metadata, refused as `load` refuses
        (CheckpointError naming `source`): check a checkpoint before writing it."""
        try:
            return cls._build(source, tensors, metadata, layout, require_editor)
        except (KeyError, TypeError, ValueError, AttributeError) as error:
            # Metadata of the wrong shape (a hand-edited or corrupt file): refuse, name it.
            raise CheckpointError(
                f"{source}: malformed metadata ({type(error).__name__}: {error})"
            ) from None

    @classmethod
    def _build(
        cls,
        path: str | Path,
        tensors: dict[str, torch.Tensor],
        metadata: CheckpointMetadata,
        layout: contract.ObservationLayout | None,
        require_editor: bool,
    ) -> ShieldPolicy:
        problems: list[str] = []
        if layout is None:
            layout = contract.layout_for_task(metadata.task)
        if metadata.robot != layout.robot:
            problems.append(f"robot: checkpoint has {metadata.robot!r}, expected {layout.robot!r}")
        problems += layout.mismatches(metadata.layout)
        networks = metadata.networks
        if require_editor and "se" not in networks:
            problems.append(
                f"no safety editor (SE) in this {metadata.algorithm!r} checkpoint"
            )
        try:
            checked_gate_threshold(metadata.effective_gate_threshold)
        except ValueError as error:
            problems.append(str(error))
        if problems:
            raise CheckpointError(f"{path}: " + "; ".join(problems))
        recorded_layout = contract.layout_for_task(metadata.task)
        editor_inputs = metadata.effective_editor_inputs
        if editor_inputs not in contract.EDITOR_INPUTS:
            raise CheckpointError(f"{path}: unknown editor_inputs {editor_inputs!r}; expected "
                                  f"one of {contract.EDITOR_INPUTS}")
        editor_layout = contract.editor_layout(recorded_layout, editor_inputs)
        if metadata.editor_layout is not None:
            editor_problems = editor_layout.mismatches(metadata.editor_layout)
            if editor_problems:
                raise CheckpointError(f"{path}: editor layout " + "; ".join(editor_problems))
        proposer_name = "um" if "um" in networks else "policy"
        modules = {name: build_network(spec) for name, spec in networks.items()}
        load_modules(path, tensors, modules)
        if modules[proposer_name].input_dim != recorded_layout.stacked_dim:
            raise CheckpointError(
                f"{path}: policy input {modules[proposer_name].input_dim} does not match the "
                f"layout's stacked dimension {recorded_layout.stacked_dim}"
            )
        for name in ("se", "gate"):
            if name in modules and modules[name].input_dim != editor_layout.stacked_dim + 2:
                raise CheckpointError(
                    f"{path}: {name} input {modules[name].input_dim} does not match its "
                    f"{editor_inputs!r} inputs ({editor_layout.stacked_dim} + {ACTION_DIM})"
                )
        return cls(modules[proposer_name], modules.get("se"), recorded_layout, metadata,
                   modules.get("gate"))

    @torch.inference_mode()
    def act(
        self,
        observations: np.ndarray,
        proposals: np.ndarray | None = None,
        editing: bool = True,
    ) -> np.ndarray:
        """Deterministic executed actions (N, 2) for a batch of stacked observations (N, D)
        (used by evaluation). The proposals are the policy's own unless given (another
        proposal source, e.g. the scripted planner); they are edited where there is an
        editor and `editing` is on."""
        batch = torch.from_numpy(np.asarray(observations, dtype=np.float32))
        if proposals is None:
            proposal = self.proposer.deterministic(batch)
        else:
            proposal = torch.from_numpy(np.asarray(proposals, dtype=np.float32))
        if self.editor is None or not editing:
            return proposal.numpy()
        editor_input = torch.cat([batch[:, self.editor_columns], proposal], -1)
        delta = self.editor.deterministic(editor_input)
        edited = delta if self.overwrite else edit_action(proposal, delta)
        if self.gate is not None:
            edited = gated(proposal, edited, self.gate.opens(editor_input, self.gate_threshold))
        return edited.numpy()

    def editor_observation(self, observation: np.ndarray) -> np.ndarray:
        """The part of a full stacked observation (..., D) that the editor sees."""
        return np.asarray(observation)[..., self.editor_columns.numpy()]

    @torch.inference_mode()
    def propose(self, observation: np.ndarray) -> np.ndarray:
        """Deterministic proposal â in [-1, 1]^2 (float32) for one stacked observation."""
        self._observation[0].copy_(torch.from_numpy(np.asarray(observation, dtype=np.float32)))
        return self.proposer.deterministic(self._observation)[0].numpy().copy()

    @torch.inference_mode()
    def edit(
        self, editor_observation: np.ndarray, proposal: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """Deterministic edit of one proposal, given one stacked observation of
        `editor_layout`: (executed action a, SE output Δa), both float32 in [-1, 1]^2.

        a = clip(â + 2Δa, -1, 1), or a = Δa for a seditor-overwrite checkpoint; with a gate
        that stays closed, a = â and Δa = 0.
        """
        if self.editor is None:
            raise RuntimeError(f"{self.metadata.algorithm!r} checkpoint has no safety editor")
        dim = self.editor_layout.stacked_dim
        self._editor_input[0, :dim].copy_(
            torch.from_numpy(np.asarray(editor_observation, dtype=np.float32))
        )
        proposal_tensor = torch.from_numpy(np.asarray(proposal, dtype=np.float32))
        self._editor_input[0, dim:].copy_(proposal_tensor)
        if self.gate is not None and not bool(
            self.gate.opens(self._editor_input, self.gate_threshold)[0]
        ):
            return proposal_tensor.numpy().copy(), np.zeros(ACTION_DIM, dtype=np.float32)
        delta = self.editor.deterministic(self._editor_input)[0]
        action = delta if self.overwrite else edit_action(proposal_tensor, delta)
        return action.numpy().copy(), delta.numpy().copy()


def save_initial_checkpoint(
    path: str | Path,
    task: str,
    seed: int,
    algorithm: str = "seditor",
    editor_inputs: str = "cost_groups",
    edit_gate: bool = False,
) -> None:
    """A freshly initialised (untrained) checkpoint in the real format, e.g. for node tests."""
    algorithm_spec(algorithm)  # ValueError naming the known ones
    torch.manual_seed(seed)
    layout = contract.layout_for_task(task)
    editor_layout = contract.editor_layout(layout, editor_inputs)
    specs = network_specs(algorithm, layout.stacked_dim, editor_layout.stacked_dim, edit_gate)
    tensors = {
        f"{name}.{key}": value
        for name, spec in specs.items()
        for key, value in build_network(spec).state_dict().items()
    }
    save_checkpoint(
        path,
        tensors,
        policy_metadata(algorithm, task, seed, steps=0, command="save_initial_checkpoint",
                        editor_inputs=editor_inputs, edit_gate=edit_gate),
    )
