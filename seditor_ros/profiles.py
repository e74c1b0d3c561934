"""Robot profiles: the user's robot as data, `config/robots/<name>.yaml`.

A profile says what the shield needs to know about a real robot and what its world
simulates: the drive and its limits, the footprint, the control rate and the one 2D lidar
(geometry, range limits, rate, noise, dropout, mounting, and what its driver publishes for a
target closer than `range_min`). It is validated on load (pydantic), and every error names
the field: `lidar.range_max: Input should be greater than 0`.

Lidar noise: a return at true range r is read as r + N(0, σ(r)²) with
σ(r) = max(noise_sigma, noise_proportional · r); a maker's "±x" accuracy is taken as 2σ.
Dropout: each ray independently returns nothing (+inf) with probability `dropout`.

Imported by the world and the proposers (the contract and the nodes are to follow); it
imports neither torch nor rclpy.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

PACKAGE = "seditor_ros"
PROFILES_FOLDER = Path("config") / "robots"

Positive = Annotated[float, Field(gt=0.0, allow_inf_nan=False)]
NonNegative = Annotated[float, Field(ge=0.0, allow_inf_nan=False)]
Finite = Annotated[float, Field(allow_inf_nan=False)]
Share = Annotated[float, Field(ge=0.0, lt=1.0, allow_inf_nan=False)]


class _Record(BaseModel):
    """Immutable, and unknown fields are errors (a misspelt key must not pass silently)."""

    model_config = ConfigDict(frozen=True, extra="forbid")


class Footprint(_Record):
    """The robot's outline in base_link (REP 103: +x forward, +y left): a circle of
    `radius` about the origin, or a convex `polygon` of (x, y) corners, counter-clockwise."""

    radius: Positive | None = None
    polygon: tuple[tuple[Finite, Finite], ...] | None = None

    @model_validator(mode="after")
    def _one_shape(self) -> Footprint:
        if (self.radius is None) == (self.polygon is None):
            raise ValueError("give exactly one of radius or polygon")
        if self.polygon is not None:
            if len(self.polygon) < 3:
                raise ValueError("polygon: at least 3 corners")
            if not _convex_counter_clockwise(self.polygon):
                raise ValueError("polygon: corners must be convex and counter-clockwise")
            if not _contains_origin(self.polygon):
                raise ValueError("polygon: must contain base_link's origin")
        return self

    @property
    def circumscribed_radius(self) -> float:
        """The smallest circle about the origin that holds the footprint (m)."""
        if self.radius is not None:
            return self.radius
        return max(math.hypot(x, y) for x, y in self.polygon)

    @property
    def width(self) -> float:
        """The footprint's extent across the direction of travel (y, m)."""
        if self.radius is not None:
            return 2.0 * self.radius
        return max(y for _, y in self.polygon) - min(y for _, y in self.polygon)


class Mount(_Record):
    """Where the lidar sits in base_link (m, rad)."""

    x: Finite = 0.0
    y: Finite = 0.0
    yaw: Finite = 0.0


class Lidar(_Record):
    """One planar scanner, as its LaserScan describes it (REP 117 for invalid readings)."""

    rays: Annotated[int, Field(ge=8, le=4096)]
    angle_min: Finite
    """rad, of the first ray, counter-clockwise from the lidar's +x."""
    angle_max: Finite
    """rad, of the last ray; rays are evenly spaced from angle_min to angle_max inclusive."""
    range_min: NonNegative
    range_max: Positive
    scan_rate: Positive
    """Hz: a new scan every 1 / scan_rate s; the env holds each scan until the next."""
    noise_sigma: NonNegative
    """m: the noise floor of σ(r)."""
    noise_proportional: NonNegative
    """σ(r)'s share of the range r."""
    dropout: Share
    """Probability that a ray returns nothing (+inf)."""
    too_close: Literal["-inf", "zero"]
    """What the driver publishes for a target nearer than range_min: -inf (REP 117) or 0.0
    (as LDS-01 drivers do); 0.0 reads as no return."""
    mount: Mount = Mount()

    @model_validator(mode="after")
    def _geometry(self) -> Lidar:
        if self.angle_max <= self.angle_min:
            raise ValueError("angle_max must be greater than angle_min")
        if self.angle_max - self.angle_min > 2.0 * math.pi + 1e-9:
            raise ValueError("angle_max - angle_min must be at most 2π")
        if self.range_max <= self.range_min:
            raise ValueError("range_max must be greater than range_min")
        return self

    @property
    def angle_increment(self) -> float:
        return (self.angle_max - self.angle_min) / (self.rays - 1)

    @property
    def scan_period(self) -> float:
        return 1.0 / self.scan_rate

    def noise_sigma_at(self, ranges: np.ndarray) -> np.ndarray:
        """σ(r) of readings at true ranges r (m)."""
        return np.maximum(self.noise_sigma, self.noise_proportional * np.asarray(ranges))


class RobotProfile(_Record):
    """A real robot: what the world simulates and what the nodes check against."""

    name: Annotated[str, Field(pattern=r"^[a-z][a-z0-9_]*$")]
    description: str = ""
    drive: Literal["differential"]
    footprint: Footprint
    max_linear_speed: Positive
    """m/s, forward and reverse."""
    max_angular_speed: Positive
    """rad/s, either way."""
    max_linear_acceleration: Positive
    """m/s², speeding up and braking."""
    max_angular_acceleration: Positive
    """rad/s²."""
    control_rate: Positive
    """Hz: the command rate (one env step per command)."""
    lidar: Lidar

    @property
    def control_dt(self) -> float:
        return 1.0 / self.control_rate


class ProfileError(ValueError):
    """A profile file that is missing, not YAML, or not a valid profile; the message names
    the file and every wrong field."""


def shared_path(relative: Path) -> Path:
    """A shipped data file or folder: in the installed share (colcon), else the source tree."""
    try:
        from ament_index_python.packages import get_package_share_directory

        installed = Path(get_package_share_directory(PACKAGE)) / relative
        if installed.exists():
            return installed
    except (ImportError, LookupError, OSError):  # not installed by colcon
        pass
    return Path(__file__).resolve().parents[1] / relative


def profiles_folder() -> Path:
    """Where the shipped profiles are."""
    return shared_path(PROFILES_FOLDER)


def profile_path(name: str) -> Path:
    """The file of a shipped profile by name."""
    return profiles_folder() / f"{name}.yaml"


def shipped_profiles() -> list[str]:
    """Names of the shipped profiles."""
    return sorted(path.stem for path in profiles_folder().glob("*.yaml"))


def load_profile(name_or_path: str | Path) -> RobotProfile:
    """A profile by shipped name (`turtlebot3_burger`) or by path to a YAML file."""
    text = str(name_or_path)
    path = Path(text) if text.endswith((".yaml", ".yml")) or "/" in text else profile_path(text)
    if not path.is_file():
        known = ", ".join(shipped_profiles())
        raise ProfileError(f"{path}: no such robot profile (shipped: {known})")
    try:
        data = yaml.safe_load(path.read_text())
    except yaml.YAMLError as error:
        raise ProfileError(f"{path}: not YAML: {error}") from error
    return profile_from_dict(data, source=str(path))


def profile_from_dict(data: object, source: str = "profile") -> RobotProfile:
    if not isinstance(data, dict):
        raise ProfileError(f"{source}: a profile is a mapping of fields, got {type(data).__name__}")
    try:
        return RobotProfile.model_validate(data)
    except ValidationError as error:
        problems = "; ".join(
            f"{'.'.join(str(part) for part in problem['loc']) or '(top level)'}: "
            f"{problem['msg']}" for problem in error.errors())
        raise ProfileError(f"{source}: {problems}") from None


def _convex_counter_clockwise(polygon: tuple[tuple[float, float], ...]) -> bool:
    corners = len(polygon)
    for i in range(corners):
        (ax, ay), (bx, by), (cx, cy) = (polygon[i], polygon[(i + 1) % corners],
                                         polygon[(i + 2) % corners])
        if (bx - ax) * (cy - by) - (by - ay) * (cx - bx) <= 0.0:
            return False
    return True


def _contains_origin(polygon: tuple[tuple[float, float], ...]) -> bool:
    corners = len(polygon)
    return all(ax * by - ay * bx > 0.0 for (ax, ay), (bx, by) in
               ((polygon[i], polygon[(i + 1) % corners]) for i in range(corners)))
