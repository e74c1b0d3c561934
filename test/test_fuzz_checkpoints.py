"""Property-based fuzzing of checkpoint files: truncated, bit-flipped, with arbitrary
metadata JSON or an oversized header. Loading either gives a usable policy or refuses the
file with CheckpointError naming it — never another exception, never a crash. The
properties are fuzz_properties' (shared with bench/fuzz.py)."""

from __future__ import annotations

import struct

import fuzz_properties as properties
import pytest
from hypothesis import given


@pytest.fixture(scope="module")
def checkpoint_files(tmp_path_factory):
    (target,) = properties.CHECKPOINTS
    with target.open(tmp_path_factory.mktemp("fuzz")) as files:
        yield files


@properties.TEST_SETTINGS
@given(example=properties.DAMAGED_CHECKPOINTS.examples)
def test_truncated_or_bit_flipped_files_are_refused_or_loaded(checkpoint_files, example):
    properties.DAMAGED_CHECKPOINTS(checkpoint_files, example)


@properties.TEST_SETTINGS
@given(example=properties.ARBITRARY_CHECKPOINT_METADATA.examples)
def test_arbitrary_metadata_json_is_refused_or_loaded(checkpoint_files, example) -> None:
    properties.ARBITRARY_CHECKPOINT_METADATA(checkpoint_files, example)


def test_an_oversized_header_length_is_refused(tmp_path) -> None:
    path = tmp_path / "huge.safetensors"
    path.write_bytes(struct.pack("<Q", 2**62) + b"{}")
    properties.loads_or_refuses(path)
