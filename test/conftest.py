"""Test session set-up. DDS discovery is confined to this machine and to a domain of this
run's own, before anything can import rclpy, so parallel runs never hear each other. Under
pytest-xdist every worker takes a domain of its own, spread from the run's, so the workers'
nodes (and the console scripts they start, which inherit the environment) never hear each
other."""

import os
from pathlib import Path

import pytest

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
_RUN_DOMAIN = int(os.environ.get("ROS_DOMAIN_ID", os.getpid() % 90 + 10))
_WORKER = int(os.environ.get("PYTEST_XDIST_WORKER", "gw0").removeprefix("gw"))
_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
# Domains 10-99 (clear of 0, everyone's default, within ROS 2's portable range), the workers
# spread evenly over them: two runs share a domain only if theirs differ by a multiple of
# the spacing.
os.environ["ROS_DOMAIN_ID"] = str(10 + (_RUN_DOMAIN - 10 + _WORKER * (90 // _WORKERS)) % 90)


@pytest.fixture
def ros():
    """A RosHarness (own Context and executor) for one test, closed afterwards."""
    from test_nodes_support import RosHarness  # imports rclpy: after the environment

    harness = RosHarness()
    yield harness
    harness.close()


@pytest.fixture(scope="module")
def checkpoint(tmp_path_factory) -> Path:
    """A UM+SE checkpoint of noise-perturbed fresh policies, in the real format."""
    from test_nodes_support import random_checkpoint

    return random_checkpoint(tmp_path_factory.mktemp("checkpoints"))
