"""Robot profiles (config/robots/*.yaml): the shipped ones load with their makers' numbers,
and a wrong file is refused with a message naming the file and the field."""

from __future__ import annotations

import copy
import math
from pathlib import Path

import pytest
import yaml

from seditor_ros.profiles import (
    ProfileError,
    load_profile,
    profile_from_dict,
    profile_path,
    shipped_profiles,
)

BURGER = yaml.safe_load(profile_path("turtlebot3_burger").read_text())


def test_the_two_shipped_profiles_load_with_their_makers_numbers() -> None:
    assert shipped_profiles() == ["jackal", "turtlebot3_burger"]
    burger, jackal = load_profile("turtlebot3_burger"), load_profile("jackal")
    assert (burger.max_linear_speed, burger.max_angular_speed) == (0.22, 2.84)
    assert burger.footprint.radius == pytest.approx(0.105)
    lds = burger.lidar
    assert (lds.rays, lds.range_min, lds.range_max, lds.scan_rate) == (360, 0.12, 3.5, 5.0)
    assert math.degrees(lds.angle_increment) == pytest.approx(1.0, abs=1e-4)
    assert lds.too_close == "zero"
    # ±15 mm below 0.5 m and ±5 % above, as 2σ.
    assert 2 * lds.noise_sigma_at([0.3, 2.0]) == pytest.approx([0.015, 0.10])
    assert (jackal.max_linear_speed, jackal.max_angular_speed) == (2.0, 4.0)
    assert (jackal.footprint.width, jackal.footprint.circumscribed_radius) == pytest.approx(
        (0.33, math.hypot(0.21, 0.165)))
    scanner = jackal.lidar
    assert scanner.rays == 541 and math.degrees(scanner.angle_increment) == pytest.approx(0.5)
    assert math.degrees(scanner.angle_max - scanner.angle_min) == pytest.approx(270.0)


def changed(path: str, value) -> dict:
    """BURGER with one field (dotted path) set, or removed when value is ...."""
    data = copy.deepcopy(BURGER)
    *parents, key = path.split(".")
    node = data
    for parent in parents:
        node = node[parent]
    if value is ...:
        del node[key]
    else:
        node[key] = value
    return data


@pytest.mark.parametrize(("path", "value", "message"), [
    ("max_linear_speed", ..., r"max_linear_speed: Field required"),
    ("max_linear_speed", -0.2, r"max_linear_speed: Input should be greater than 0"),
    ("max_angular_speed", "fast", r"max_angular_speed: Input should be a valid number"),
    ("control_rate", float("nan"), r"control_rate: Input should be a finite number"),
    ("lidar.range_min", -0.1, r"lidar.range_min: Input should be greater than or equal to 0"),
    ("lidar.range_max", 0.1, r"lidar: Value error, range_max must be greater than range_min"),
    ("lidar.angle_max", -1.0, r"lidar: Value error, angle_max must be greater than angle_min"),
    ("lidar.rays", 2.5, r"lidar.rays: Input should be a valid integer"),
    ("lidar.dropout", 1.0, r"lidar.dropout: Input should be less than 1"),
    ("lidar.too_close", "nan", r"lidar.too_close: Input should be '-inf' or 'zero'"),
    ("lidar.mount.z", 0.17, r"lidar.mount.z: Extra inputs are not permitted"),
    ("drive", "ackermann", r"drive: Input should be 'differential'"),
    ("footprint.polygon", [[0.1, 0.1], [-0.1, 0.1], [0.0, -0.1]],
     r"footprint: Value error, give exactly one of radius or polygon"),
    ("wheel_base", 0.16, r"wheel_base: Extra inputs are not permitted"),
])
def test_a_wrong_field_is_refused_naming_it(tmp_path: Path, path: str, value, message: str) -> None:
    file = tmp_path / "robot.yaml"
    file.write_text(yaml.safe_dump(changed(path, value)))
    with pytest.raises(ProfileError, match=rf"robot\.yaml: .*{message}"):
        load_profile(file)


@pytest.mark.parametrize(("polygon", "message"), [
    ([[0.2, 0.1], [0.2, -0.1], [-0.2, -0.1], [-0.2, 0.1]],
     "corners must be convex and counter-clockwise"),
    ([[0.3, -0.1], [0.5, -0.1], [0.5, 0.1]], "must contain base_link's origin"),
    ([[0.2, 0.1], [-0.2, 0.1]], "at least 3 corners"),
])
def test_a_footprint_polygon_must_be_a_convex_outline_around_the_robot(polygon, message) -> None:
    data = changed("footprint", {"polygon": polygon})
    with pytest.raises(ProfileError, match=rf"footprint: Value error, polygon: {message}"):
        profile_from_dict(data)


def test_a_missing_or_unreadable_file_is_refused_with_the_reason(tmp_path: Path) -> None:
    with pytest.raises(ProfileError, match=r"no such robot profile \(shipped: jackal, "
                                           r"turtlebot3_burger\)"):
        load_profile("turtlebot4")
    (tmp_path / "broken.yaml").write_text("name: [unclosed\n")
    with pytest.raises(ProfileError, match=r"broken\.yaml: not YAML"):
        load_profile(tmp_path / "broken.yaml")
    (tmp_path / "list.yaml").write_text("- 1\n- 2\n")
    with pytest.raises(ProfileError, match="a profile is a mapping of fields, got list"):
        load_profile(tmp_path / "list.yaml")


def test_a_profile_is_immutable() -> None:
    burger = load_profile("turtlebot3_burger")
    with pytest.raises(ValueError, match="frozen"):
        burger.max_linear_speed = 1.0  # type: ignore[misc]
