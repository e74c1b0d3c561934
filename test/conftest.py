"""Test session set-up. DDS discovery is confined to this machine and to a domain of this
run's own, before anything can import rclpy, so parallel runs never hear each other."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(os.getpid() % 90 + 10))

from pathlib import Path

import pytest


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
