"""Property-based fuzzing (hypothesis) of what the shield nodes read: scans, IMU, odometry,
magnetometer, proposals and proposal stamps, valid or hostile, delivered through the nodes'
own subscription callbacks on a real node. The properties are fuzz_properties' (shared with
bench/fuzz.py, which runs them with a larger budget of fresh examples); here each runs a
bounded number of fixed examples."""

from __future__ import annotations

import fuzz_properties as properties
import pytest
from hypothesis import given


@pytest.fixture(scope="module", params=properties.SHIELDS, ids=lambda target: target.name)
def shield(request, tmp_path_factory):
    with request.param.open(tmp_path_factory.mktemp("fuzz")) as node:
        yield node


@pytest.fixture(scope="module", params=properties.STAMPED_SHIELDS,
                ids=lambda target: target.name)
def stamped_shield(request, tmp_path_factory):
    with request.param.open(tmp_path_factory.mktemp("fuzz")) as node:
        yield node


@properties.TEST_SETTINGS
@given(example=properties.HOSTILE_SCANS.examples)
def test_hostile_scans_stop_the_robot_or_are_read_as_rep_117(shield, example) -> None:
    properties.HOSTILE_SCANS(shield, example)


@properties.TEST_SETTINGS
@given(example=properties.HOSTILE_VECTOR_SENSORS.examples)
def test_hostile_vector_sensors_stop_the_robot_when_not_finite(shield, example) -> None:
    properties.HOSTILE_VECTOR_SENSORS(shield, example)


@properties.TEST_SETTINGS
@given(example=properties.HOSTILE_PROPOSALS.examples)
def test_hostile_proposals_give_zero_or_a_bounded_command(shield, example) -> None:
    properties.HOSTILE_PROPOSALS(shield, example)


@properties.TEST_SETTINGS
@given(example=properties.HOSTILE_PROPOSAL_STAMPS.examples)
def test_any_proposal_stamps_give_bounded_edits_and_matching_ones_are_edited(
    stamped_shield, example
) -> None:
    properties.HOSTILE_PROPOSAL_STAMPS(stamped_shield, example)
