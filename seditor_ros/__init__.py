"""seditor_ros: the SEditor safety shield (contract, policy, trainer, nodes)."""
