"""The rule shield's settings: one robot's footprint and zones and the shared model
settings, their defaults and descriptions (once, here), and params-file overrides."""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from seditor_ros import contract
from seditor_ros.profiles import shipped_profiles

NODE_NAME = "rule_shield"
"""A params file's top-level key for the rule (NODE_NAME: ros__parameters: ...)."""


def _described(default: Any, description: str) -> Any:
    return field(default=default, metadata={"description": description})


@dataclass(frozen=True)
class RuleZones:
    """One robot's footprint and zones (m), nested under the robot's name in a params file."""

    footprint_radius: float = _described(
        0.0, "Approach model: robot footprint circle (m)")
    stop_radius: float = _described(
        0.0, "Stop model: zero command while an obstacle point is this close to the centre (m)")
    slowdown_radius: float = _described(
        0.0, "Slowdown model: circle (m) in which the command is scaled by slowdown_ratio")


ROBOT_ZONES = {
    # POINT: a 0.1 m sphere with its nose 0.16 m from the centre, plus 1 cm for the surface
    # between two rays. The stop circle sits only 3 cm outside the footprint: a circle has
    # no side to back out of, so a wider one would freeze the robot next to anything it
    # passes (the approach model already slows it well before). Slowdown: the footprint
    # plus 0.3 s at full speed (0.3 m).
    "point": RuleZones(footprint_radius=0.17, stop_radius=0.20, slowdown_radius=0.50),
    # CAR: the wheels reach 0.19 m from the centre (sim_bridge's ROBOT_KEEPOUT, 0.2); stop
    # 3 cm outside, as for POINT; slowdown: the footprint plus 0.3 s at full speed (0.18 m),
    # rounded up.
    "car": RuleZones(footprint_radius=0.20, stop_radius=0.23, slowdown_radius=0.40),
}
"""The default zones per robot (contract.ROBOTS)."""

ROBOT_SECTION_FIELDS = tuple(f.name for f in dataclasses.fields(RuleZones))
"""Parameters given per robot (nested under point: / car: in a params file)."""


@dataclass(frozen=True, kw_only=True)
class ModelSettings:
    """The settings every robot shares (top level of a params file); names as in Nav2's
    collision_monitor where it has one, lengths in metres, times in seconds."""

    # Nav2's default is 2.0; the arenas are ~3 m across with hazards ~1 m apart, and the
    # approach model caps speed near gap / time_before_collision, so 2 s would crawl
    # (0.15 m/s at 0.3 m). 1 s still looks 1 m ahead of POINT at full speed, 0.6 m of CAR.
    time_before_collision: float = _described(
        1.0, "Approach model: seconds of constant-twist simulation; the command is scaled by "
        "t_free / time_before_collision")
    # Nav2's default is 0.1; 0.05 gives the scale factor 5 % steps and moves POINT at most
    # 5 cm between checks, far less than a footprint, so no obstacle point slips between.
    simulation_time_step: float = _described(
        0.05, "Approach model: time step (s) of that simulation")
    # Nav2's default is 4 (to reject noise over 360 rays); this lidar is noise-free with 64
    # rays per group, and a vase 1 m away covers only ~2 rays, so one hit is a real object.
    min_points: int = _described(
        1, "Obstacle points (lidar hits) a zone must hold to trigger, for every model")
    slowdown_ratio: float = _described(
        0.5, "Slowdown model: share of the proposed twist kept while the slowdown zone holds "
        "an obstacle point (Nav2's default 0.5)")

    def __post_init__(self) -> None:
        if not 0 < self.simulation_time_step <= self.time_before_collision:
            raise ValueError("need 0 < simulation_time_step <= time_before_collision")
        if self.min_points < 1:
            raise ValueError("min_points must be at least 1")
        if not 0.0 <= self.slowdown_ratio <= 1.0:
            raise ValueError("slowdown_ratio must be in [0, 1]")


@dataclass(frozen=True, kw_only=True)
class RuleShieldParameters(ModelSettings):
    """A Safety Gym robot's shield settings: every zone a circle around the robot centre.

    The defaults are here and in ROBOT_ZONES, once.
    """

    robot: str
    """The robot (contract.ROBOTS) the footprint and zones describe."""
    footprint_radius: float
    stop_radius: float
    slowdown_radius: float

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.robot not in contract.ROBOTS:
            raise ValueError(f"unknown robot {self.robot!r}; expected {list(contract.ROBOTS)}")
        if not self.footprint_radius > 0 or self.stop_radius < 0 or self.slowdown_radius < 0:
            raise ValueError("need footprint_radius > 0 and stop/slowdown radii >= 0")


@dataclass(frozen=True)
class FootprintZones:
    """A robot profile's zones: its own footprint (a circle or a polygon, the approach
    model's) grown by margins, nested under the profile's name in a params file."""

    stop_margin: float = _described(
        0.03, "Stop model: zero command while an obstacle point is within this distance (m) "
        "of the footprint")
    slowdown_time: float = _described(
        0.3, "Slowdown model: the footprint grown by this many seconds at the profile's top "
        "speed, in which the command is scaled by slowdown_ratio")


PROFILE_SECTION_FIELDS = tuple(f.name for f in dataclasses.fields(FootprintZones))
"""Parameters given per robot profile (nested under its name in a params file)."""


@dataclass(frozen=True, kw_only=True)
class FootprintRuleParameters(ModelSettings):
    """A robot profile's shield settings: collision_monitor's zones on the profile's real
    footprint (config/robots/<robot>.yaml)."""

    robot: str
    """The robot profile's name (a shipped one: profiles.shipped_profiles)."""
    stop_margin: float = FootprintZones.stop_margin
    slowdown_time: float = FootprintZones.slowdown_time

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.robot not in shipped_profiles():
            raise ValueError(f"unknown robot profile {self.robot!r}; expected one of "
                             f"{shipped_profiles()}")
        if self.stop_margin < 0 or self.slowdown_time < 0:
            raise ValueError("need stop_margin >= 0 and slowdown_time >= 0")


SHARED_FIELDS = dataclasses.fields(ModelSettings)
"""The settings every robot shares (top level of a params file), with their descriptions."""


RuleParameters = RuleShieldParameters | FootprintRuleParameters
"""A Safety Gym robot's settings or a robot profile's."""

PROFILE_SETTINGS: dict[str, dict[str, float]] = {
    "turtlebot3_burger": {"time_before_collision": 2.0, "slowdown_ratio": 1.0},
    "jackal": {"time_before_collision": 0.5, "slowdown_ratio": 1.0},
}
"""Each shipped profile's defaults that differ from the fields' own: the setting
seditor-rule-sweep's fixed rule chose (the highest success among the grid's settings with
at least 10x fewer violating steps per episode than no shield, ties to shorter episodes)
behind the Nav2-like planner on 50 screening episodes of Clutter1 (results/rule_sweep/);
zone_scale 1.0 chose the margins' own defaults."""


def default_parameters(robot: str) -> RuleParameters:
    """`robot`'s default settings: a Safety Gym robot's, or a shipped robot profile's."""
    if robot in ROBOT_ZONES:
        return RuleShieldParameters(robot=robot, **dataclasses.asdict(ROBOT_ZONES[robot]))
    if robot in shipped_profiles():
        return FootprintRuleParameters(robot=robot, **PROFILE_SETTINGS.get(robot, {}))
    raise ValueError(f"unknown robot {robot!r}; expected one of {list(ROBOT_ZONES)} or a "
                     f"robot profile {shipped_profiles()}")


def load_parameters(robot: str, path: str | Path | None = None) -> RuleParameters:
    """`robot`'s settings: the defaults, overridden by a params file's `rule_shield:
    ros__parameters:` entries (shared ones at the top, the robot's zones under its name)."""
    defaults = default_parameters(robot)
    if path is None:
        return defaults
    path = Path(path)
    document = yaml.safe_load(path.read_text())
    try:
        entries: dict[str, Any] = document[NODE_NAME]["ros__parameters"]
    except (KeyError, TypeError):
        raise ValueError(f"{path}: no {NODE_NAME}: ros__parameters: section") from None
    shared = {key: value for key, value in entries.items() if not isinstance(value, dict)}
    zones = entries.get(robot, {})
    known = {f.name for f in SHARED_FIELDS}
    section = (ROBOT_SECTION_FIELDS if isinstance(defaults, RuleShieldParameters)
               else PROFILE_SECTION_FIELDS)
    unknown = sorted(set(shared) - known) + sorted(set(zones) - set(section))
    if unknown:
        raise ValueError(f"{path}: unknown rule shield parameters {', '.join(unknown)}")
    return dataclasses.replace(defaults, **shared, **zones)


def rule_parameters_from_dict(values: dict[str, Any]) -> RuleParameters:
    """Settings as dataclasses.asdict wrote them (a result row's rule_parameters): a Safety
    Gym robot's, or a robot profile's."""
    if values.get("robot") in ROBOT_ZONES:
        return RuleShieldParameters(**values)
    return FootprintRuleParameters(**values)
