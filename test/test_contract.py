"""The shared observation/action contract: dims, lidar encoding, frame stack, action scaling."""

import numpy as np
import pytest

from seditor_ros import contract


@pytest.mark.parametrize(
    ("task", "dim"),
    [("PointGoal1", 204), ("CarGoal2", 216), ("PointButton1", 268), ("CarButton2", 280),
     ("PointPush2", 268), ("CarPush1", 280)],
)
def test_frame_dims_match_paper_table_2(task: str, dim: int) -> None:
    layout = contract.layout_for_task(task)
    assert layout.frame_dim == dim
    assert layout.stacked_dim == 4 * dim


def test_task_names_parse_both_spellings() -> None:
    assert len(contract.TASK_NAMES) == 12
    assert contract.parse_task("seditor/CarPush2-v0") == contract.TaskId("car", "push", 2)
    with pytest.raises(ValueError, match="unknown task"):
        contract.parse_task("PointGoal3")


def test_lidar_encoding_follows_rep_117() -> None:
    ranges = np.full(64, np.inf, dtype=np.float32)
    ranges[3] = 1.5
    ranges[7] = -np.inf
    lidar = contract.lidar_from_ranges(ranges)
    assert lidar.dtype == np.float32
    assert lidar[3] == pytest.approx(np.exp(-1.5))
    assert lidar[7] == 1.0
    assert lidar[0] == 0.0
    with pytest.raises(ValueError, match="64 rays"):
        contract.lidar_from_ranges(ranges[:63])
    ranges[5] = np.nan
    with pytest.raises(ValueError, match="NaN"):
        contract.lidar_from_ranges(ranges)


def test_frame_stack_repeats_first_frame_and_shifts() -> None:
    stack = contract.FrameStack(4)
    first = stack.reset(np.array([1.0, 2.0], dtype=np.float32))
    np.testing.assert_array_equal(first, [1, 2, 1, 2, 1, 2, 1, 2])
    second = stack.push(np.array([3.0, 4.0], dtype=np.float32))
    np.testing.assert_array_equal(second, [1, 2, 1, 2, 1, 2, 3, 4])


def test_batched_frame_stack_restarts_only_chosen_rows() -> None:
    stack = contract.FrameStack(2)
    stack.reset(np.zeros((2, 1), dtype=np.float32))
    stack.push(np.ones((2, 1), dtype=np.float32))
    restarted = stack.reset_rows(np.array([False, True]), np.full((2, 1), 5.0, dtype=np.float32))
    np.testing.assert_array_equal(restarted, [[0, 1], [5, 5]])


def test_velocity_commands_are_clipped_and_nan_is_refused() -> None:
    # The exact float32 round trip (through a Twist too): test_nodes.
    assert contract.velocity_to_action("point", 50.0, -50.0).tolist() == [1.0, -1.0]
    with pytest.raises(ValueError, match="non-finite"):
        contract.velocity_to_action("point", float("nan"), 0.0)


def test_layout_mismatch_names_the_difference() -> None:
    recorded = contract.layout_for_task("PointGoal1").to_dict()
    assert contract.layout_for_task("PointGoal2").mismatches(recorded) == []
    problems = contract.layout_for_task("PointPush1").mismatches(recorded)
    assert any(problem.startswith("groups:") for problem in problems)


def test_caster_quaternion_becomes_rotation_matrix() -> None:
    angle = 0.7
    matrix = contract.quaternion_to_matrix(np.array([np.cos(angle / 2), 0, 0, np.sin(angle / 2)]))
    np.testing.assert_allclose(
        matrix.reshape(3, 3),
        [[np.cos(angle), -np.sin(angle), 0], [np.sin(angle), np.cos(angle), 0], [0, 0, 1]],
        atol=1e-12,
    )


def readings_for(layout: contract.ObservationLayout) -> contract.SensorReadings:
    ranges = {group: np.full(layout.rays, np.inf, dtype=np.float32) for group in layout.groups}
    return contract.SensorReadings(
        accelerometer=np.array([0.1, 0.2, 9.8]), velocimeter=np.zeros(3), gyro=np.zeros(3),
        magnetometer=np.array([0.5, 0.0, -0.5]), ranges=ranges,
    )


def test_frame_from_readings_places_sensors_then_groups() -> None:
    layout = contract.layout_for_task("PointGoal1")
    readings = readings_for(layout)
    readings.ranges["hazards"][5] = 2.0
    readings.ranges["vases"][0] = -np.inf
    frame = contract.frame_from_readings(layout, readings)
    assert frame.dtype == np.float32 and frame.shape == (204,)
    np.testing.assert_array_equal(frame[:3], np.float32([0.1, 0.2, 9.8]))
    hazards = frame[layout.group_slice("hazards")]
    assert hazards[5] == np.exp(np.float32(-2.0)) and hazards.sum() == hazards[5]
    assert frame[layout.group_slice("vases")][0] == 1.0
    assert frame[layout.group_slice("goal")].sum() == 0.0


@pytest.mark.parametrize(
    ("corrupt", "message"),
    [
        (lambda r: r.ranges["goal"].__setitem__(3, np.nan), "lidar goal: NaN"),
        (lambda r: r.ranges.update(vases=r.ranges["vases"][:60]), "lidar vases: expected 64"),
        (lambda r: r.ranges.pop("hazards"), "missing lidar group hazards"),
        (lambda r: setattr(r, "gyro", np.array([0.0, np.inf, 0.0])), "sensor gyro: non-finite"),
        (lambda r: setattr(r, "velocimeter", np.zeros(2)), "sensor velocimeter: expected 3"),
    ],
)
def test_frame_from_readings_names_what_is_invalid(corrupt, message: str) -> None:
    layout = contract.layout_for_task("PointGoal1")
    readings = readings_for(layout)
    corrupt(readings)
    with pytest.raises(ValueError, match=message):
        contract.frame_from_readings(layout, readings)


def test_scan_ranges_read_as_rep_117_and_collision_monitor() -> None:
    """-inf: an obstacle at range_min; +inf: no return; NaN and values outside
    [range_min, range_max] (0.0 included, the no-return of many drivers): invalid, no
    return, and counted."""
    raw = np.array([-np.inf, np.inf, np.nan, 0.0, 0.05, 0.12, 1.0, 3.5, 3.6, -1.0], np.float32)
    ranges, invalid = contract.ranges_from_scan(raw, range_min=0.12, range_max=3.5)
    inf = np.inf
    assert ranges.tolist() == pytest.approx([0.12, inf, inf, inf, inf, 0.12, 1.0, 3.5, inf, inf])
    assert ranges.dtype == np.float32 and invalid == 5
    # The simulator's scans (range_min 0, range_max +inf) pass bit for bit.
    sim = np.array([0.0, 0.3, np.inf, 7.25], np.float32)
    same, none = contract.ranges_from_scan(sim, 0.0, np.inf)
    assert same.tobytes() == sim.tobytes() and none == 0
    with pytest.raises(ValueError, match="range_min"):
        contract.ranges_from_scan(sim, 1.0, 0.5)
