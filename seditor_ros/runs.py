"""What a training run directory holds, by file name: written by the trainer, read by the
plots, the sweep and the CLIs (no torch, no rclpy)."""

POLICY_FILE = "policy.safetensors"
"""The run's latest policy checkpoint (what the nodes and seditor-eval load)."""
STATE_FILE = "trainer_state.safetensors"
"""Everything --resume needs: networks, optimisers, counters, the config."""
SNAPSHOT_DIR = "snapshots"
"""policy-<env steps>.safetensors at every checkpoint, for seditor-screen."""
METRICS_FILE = "metrics.csv"
"""One row per log interval (columns: training.trainer.METRICS_COLUMNS)."""
