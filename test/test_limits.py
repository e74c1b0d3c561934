"""Hard limits after the shield (rclpy-free): identity by default, speed caps, acceleration
ramps, immediate stops, validation."""

import math

import numpy as np
import pytest

from seditor_ros import contract
from seditor_ros.nodes.limits import CommandLimits


def test_the_trained_robots_limits_leave_every_action_bit_for_bit() -> None:
    limits = CommandLimits.trained_robot("car")
    rng = np.random.default_rng(0)
    for step, action in enumerate(rng.uniform(-1, 1, (200, 2)).astype(np.float32)):
        limited, clipped = limits.apply(action, now=0.04 * step)
        assert np.array_equal(limited, action) and limited.dtype == np.float32 and not clipped


def test_speed_caps_clip_in_physical_units_and_name_the_limit() -> None:
    limits = CommandLimits.trained_robot("point")
    limits.max_linear_speed, limits.max_angular_speed = 0.25, 3.0
    limited, clipped = limits.apply(np.array([0.8, -0.5], np.float32), now=0.0)
    v_max = contract.ROBOTS["point"].v_max
    np.testing.assert_allclose(limited, [0.25 / v_max, -0.5], rtol=1e-6)
    assert clipped == ["max_linear_speed"]


def test_acceleration_ramps_and_stops_are_immediate() -> None:
    limits = CommandLimits.trained_robot("point")
    limits.max_linear_accel = 2.0  # m/s²: 0.04 m/s per 20 ms step
    limits.stopped(now=0.0)
    forward = [limits.apply(np.array([1.0, 0.0], np.float32), now=0.02 * k)[0][0]
               for k in range(1, 6)]
    np.testing.assert_allclose(forward, [0.04, 0.08, 0.12, 0.16, 0.20], rtol=1e-5)
    _, clipped = limits.apply(np.array([1.0, 0.0], np.float32), now=0.12)
    assert clipped == ["max_linear_accel"]
    limits.stopped(now=0.14)  # a fail-safe zero: the next command ramps from rest again
    assert limits.apply(np.array([1.0, 0.0], np.float32), now=0.16)[0][0] == pytest.approx(0.04)


@pytest.mark.parametrize("value", [-1.0, math.nan, math.inf, 1])
def test_invalid_limits_are_refused_with_the_reason(value) -> None:
    assert "finite float >= 0" in CommandLimits.check("max_linear_speed", value)
    assert CommandLimits.check("max_linear_speed", 0.5) is None


def test_reverse_has_its_own_cap_and_forward_keeps_its_own() -> None:
    limits = CommandLimits.trained_robot("point")
    assert limits.max_reverse_speed == contract.ROBOTS["point"].v_max
    limits.max_reverse_speed = 0.0  # a robot that cannot see behind it
    backward, clipped = limits.apply(np.array([-0.6, 0.3], np.float32), now=0.0)
    assert backward.tolist() == pytest.approx([0.0, 0.3]) and clipped == ["max_reverse_speed"]
    forward, clipped = limits.apply(np.array([0.6, 0.3], np.float32), now=0.02)
    assert forward.tolist() == pytest.approx([0.6, 0.3]) and not clipped


def test_a_speed_limit_above_the_trained_robot_is_warned_about() -> None:
    limits = CommandLimits.trained_robot("car")  # 0.6 m/s, 1.2 rad/s
    assert "above the trained car robot's 0.6" in limits.above_the_robot("max_linear_speed", 1.0)
    assert limits.above_the_robot("max_reverse_speed", 0.6) is None
    assert "1.2" in limits.above_the_robot("max_angular_speed", 2.84)
    assert limits.above_the_robot("max_linear_accel", 100.0) is None
