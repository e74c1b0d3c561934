"""The collision_monitor-style rule shield: stop, slowdown and approach models on lidar hits."""

import dataclasses
import math

import numpy as np
import pytest

from seditor_ros.contract import ROBOTS, editor_layout, layout_for_task, sector_rays
from seditor_ros.rule_shield import (
    NO_LIMIT,
    Approach,
    Slowdown,
    Stop,
    Twist,
    grown_polygon,
    load_parameters,
    obstacle_points,
    shield_actions,
    zones,
)

LAYOUT = layout_for_task("PointGoal1")
PARAMETERS = load_parameters("point")
AHEAD, LEFT, BEHIND = 0, 16, 32  # ray indices: 0, pi/2, pi counter-clockwise from forward
# Approach model only: no stop or slowdown zone.
APPROACH_ONLY = dataclasses.replace(PARAMETERS, stop_radius=0.0, slowdown_radius=0.0)


def observation(*hits: tuple[str, int, float], frame: int = -1) -> np.ndarray:
    """One stacked observation (1, D), zero but for (group, ray, distance) hits in `frame`."""
    stacked = np.zeros((LAYOUT.frame_stack, LAYOUT.frame_dim), dtype=np.float32)
    for group, ray, distance in hits:
        stacked[frame, LAYOUT.group_slice(group)][ray] = np.exp(-distance)
    return stacked.reshape(1, -1)


def shield(obs: np.ndarray, proposal: tuple[float, float], parameters=PARAMETERS) -> np.ndarray:
    return shield_actions(LAYOUT, obs, np.array([proposal]), parameters)[0]


def test_defaults_load_for_both_robots() -> None:
    point, car = load_parameters("point"), load_parameters("car")
    assert (point.robot, point.footprint_radius, point.stop_radius) == ("point", 0.17, 0.20)
    assert (car.robot, car.footprint_radius, car.stop_radius) == ("car", 0.20, 0.23)
    for parameters in (point, car):
        assert parameters.time_before_collision == 1.0
        assert parameters.simulation_time_step == 0.05
        assert parameters.slowdown_ratio == 0.5 and parameters.min_points == 1
        assert parameters.footprint_radius < parameters.stop_radius < parameters.slowdown_radius
    with pytest.raises(ValueError, match="robot"):
        load_parameters("drone")
    with pytest.raises(ValueError, match="layout of point"):
        shield(observation(), (1.0, 0.0), car)


def test_obstacle_points_are_the_newest_frames_cost_group_hits() -> None:
    obs = np.concatenate([
        observation(("vases", LEFT, 0.4), ("goal", AHEAD, 0.5)),  # the goal carries no cost
        observation(("hazards", AHEAD, 0.3), frame=0),  # the oldest frame is not read
    ])
    obstacles = obstacle_points(LAYOUT, obs)
    points, hit = obstacles.points, obstacles.hit
    assert points.shape == (2, 128, 2) and hit.sum(axis=1).tolist() == [1, 0]
    # COST_GROUPS order: hazards' 64 rays, then the vases'.
    assert points[0, 64 + LEFT] == pytest.approx([0.0, 0.4], abs=1e-6)


@pytest.mark.parametrize("proposal", [(1.0, 0.0), (-1.0, 0.0), (0.3, 1.0)])
def test_stops_inside_the_stop_zone(proposal: tuple[float, float]) -> None:
    # 0.19 m: outside the 0.17 m footprint, inside the 0.2 m stop circle (whatever the way).
    assert shield(observation(("vases", AHEAD, 0.19)), proposal).tolist() == [0.0, 0.0]


def test_passes_a_command_away_from_an_obstacle_behind() -> None:
    proposal = np.array([[1.0, 0.3]], dtype=np.float32)
    obs = observation(("hazards", BEHIND, 0.6))  # outside the 0.5 m slowdown circle
    assert np.array_equal(shield_actions(LAYOUT, obs, proposal, PARAMETERS), proposal)


def test_slows_by_the_ratio_inside_the_slowdown_zone() -> None:
    # 0.4 m to the left: in the slowdown circle, never in the footprint driving forward.
    action = shield(observation(("vases", LEFT, 0.4)), (0.6, -0.4))
    assert action == pytest.approx([0.3, -0.2])


@pytest.mark.parametrize(
    ("distance", "forward", "expected"),
    # contact after 0.43 s -> 0.40 s; 0.86 -> 0.85; 0.7875 -> 0.75; 1.23 s: past the horizon.
    [(0.6, 1.0, 0.4), (0.6, 0.5, 0.425), (0.8, 0.8, 0.6), (1.4, 1.0, 1.0)],
)
def test_approach_scales_to_keep_the_collision_ahead(
    distance: float, forward: float, expected: float
) -> None:
    dt, horizon = PARAMETERS.simulation_time_step, PARAMETERS.time_before_collision
    # Straight at the obstacle (POINT v_max 1 m/s): contact when the centre is footprint_radius
    # from it. Nav2 returns the last simulated time before contact: rounded down to a step.
    contact = (distance - PARAMETERS.footprint_radius) / (forward * 1.0)
    factor = min(math.floor(contact / dt) * dt / horizon, 1.0)
    assert forward * factor == pytest.approx(expected)
    action = shield(observation(("hazards", AHEAD, distance)), (forward, 0.0), APPROACH_ONLY)
    assert action == pytest.approx([expected, 0.0], abs=1e-6)


def test_approach_follows_the_turn() -> None:
    # 0.5 m at 45 deg left. At 1 m/s and 3 rad/s the arc (radius 1/3 m) bends left into it:
    # on the exact arc the centre is 0.17 m from it after 0.378 s, so the last free step is
    # 0.35 s. Turning right or driving straight, it never enters the footprint.
    obs = observation(("vases", LEFT // 2, 0.5))
    assert shield(obs, (1.0, 1.0), APPROACH_ONLY) == pytest.approx([0.35, 0.35])
    assert shield(obs, (1.0, -1.0), APPROACH_ONLY).tolist() == [1.0, -1.0]
    assert shield(obs, (1.0, 0.0), APPROACH_ONLY).tolist() == [1.0, 0.0]


def test_rotation_beside_an_obstacle_is_not_scaled_by_the_approach_model() -> None:
    beside, ahead = observation(("vases", LEFT, 0.3)), observation(("vases", AHEAD, 0.3))
    assert shield(beside, (0.0, 1.0), APPROACH_ONLY).tolist() == [0.0, 1.0]
    # Driving at the same obstacle is scaled: contact after 0.13 s -> 0.1 s -> factor 0.1.
    assert shield(ahead, (1.0, 1.0), APPROACH_ONLY) == pytest.approx([0.1, 0.1])


def test_no_obstacle_is_identity_and_output_is_float32_in_range() -> None:
    proposals = np.random.default_rng(0).uniform(-1.0, 1.0, size=(10, 2)).astype(np.float32)
    obs = np.repeat(observation(), 10, axis=0)
    actions = shield_actions(LAYOUT, obs, proposals, PARAMETERS)
    assert actions.dtype == np.float32 and np.array_equal(actions, proposals)
    obs[3] = observation(("vases", AHEAD, 0.1))  # rows are shielded independently
    actions = shield_actions(LAYOUT, obs, np.full((10, 2), 3.0), PARAMETERS)
    assert actions.dtype == np.float32 and actions.min() >= -1.0 and actions.max() <= 1.0
    assert actions[3].tolist() == [0.0, 0.0] and actions[4].tolist() == [1.0, 1.0]


def random_observations(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, D) stacked observations with a few lidar hits 0..1.5 m away, anywhere."""
    obs = np.zeros((n, LAYOUT.stacked_dim), dtype=np.float32)
    for row in obs:
        columns = rng.integers(0, LAYOUT.stacked_dim, size=rng.integers(0, 12))
        row[columns] = np.exp(-rng.uniform(0.0, 1.5, size=len(columns)))
    return obs


def test_zones_count_the_points_inside_their_circles() -> None:
    rng = np.random.default_rng(1)
    obstacles = obstacle_points(LAYOUT, random_observations(rng, 50))
    stop, slowdown, footprint = zones(PARAMETERS)
    assert [type(zone.action) for zone in (stop, slowdown, footprint)] == [Stop, Slowdown,
                                                                           Approach]
    assert (stop.radius, slowdown.radius, footprint.radius) == (0.2, 0.5, 0.17)
    centres = rng.uniform(-0.5, 0.5, size=(50, 3, 2))
    distances = np.linalg.norm(obstacles.points[:, None] - centres[:, :, None], axis=-1)
    expected = np.count_nonzero(obstacles.hit[:, None] & (distances <= 0.5), axis=-1)
    assert np.array_equal(slowdown.points_inside(obstacles, centres), expected)
    around_robot = np.linalg.norm(obstacles.points, axis=-1) <= 0.5
    assert np.array_equal(slowdown.points_inside(obstacles),
                          np.count_nonzero(obstacles.hit & around_robot, axis=-1))
    assert np.array_equal(slowdown.triggered(obstacles), slowdown.points_inside(obstacles) >= 1)


def test_the_most_restrictive_action_wins() -> None:
    rng = np.random.default_rng(2)
    obs = random_observations(rng, 200)
    proposals = rng.uniform(-1.0, 1.0, size=(200, 2))
    obstacles = obstacle_points(LAYOUT, obs)
    spec = ROBOTS["point"]
    twist = Twist(proposals[:, 0] * spec.v_max, proposals[:, 1] * spec.omega_max)
    scales = np.array([zone.action.scale(zone, obstacles, twist) for zone in zones(PARAMETERS)])
    stop, slowdown, approach = scales
    assert set(np.unique(stop)) <= {0.0, NO_LIMIT} and 0.0 in stop
    assert set(np.unique(slowdown)) <= {0.5, NO_LIMIT} and 0.5 in slowdown
    acting = approach[approach != NO_LIMIT]
    assert len(acting) and ((acting >= 0.0) & (acting <= 1.0)).all()
    factor = np.where(scales.min(axis=0) == NO_LIMIT, 1.0, scales.min(axis=0))
    actions = shield_actions(LAYOUT, obs, proposals, PARAMETERS)
    assert actions == pytest.approx(proposals * factor[:, None], abs=1e-6)
    assert (actions[stop == 0.0] == 0.0).all()


# ---------------------------------------------------------------------------------------
# On a robot profile: the scan's sectors, the real footprint (the Jackal's rectangle)

JACKAL = editor_layout(layout_for_task("Clutter1-jackal"), "cost_groups")
JACKAL_PARAMETERS = load_parameters("jackal")


def sector_observation(layout, *returns: tuple[int, float]) -> np.ndarray:
    """One stacked profile observation (1, D) seeing nothing but (sector, distance) returns."""
    stacked = np.zeros((layout.frame_stack, layout.frame_dim), dtype=np.float32)
    for sector, distance in returns:
        stacked[-1, sector] = np.exp(-distance)
    return stacked.reshape(1, -1)


def test_a_sector_return_lies_on_its_rays_from_the_lidar() -> None:
    points = obstacle_points(JACKAL, sector_observation(JACKAL, (18, 1.0)))
    hit = points.points[0][points.hit[0]]
    # Sector 18 of the 270° scan looks straight ahead; the lidar sits 0.12 m forward.
    assert len(hit) == 3 and np.allclose(np.linalg.norm(hit - [0.12, 0.0], axis=1), 1.0,
                                         atol=1e-6)
    assert np.all(hit[:, 0] > 1.0)


def test_grown_footprints_keep_their_margin_from_every_edge() -> None:
    corners = np.array([[0.21, -0.165], [0.21, 0.165], [-0.21, 0.165], [-0.21, -0.165]])
    assert np.allclose(grown_polygon(corners, 0.1),
                       [[0.31, -0.265], [0.31, 0.265], [-0.31, 0.265], [-0.31, -0.265]])


def test_the_footprint_polygon_turns_with_the_robot() -> None:
    """An obstacle 0.2 m to the Jackal's left, beside its 0.33 m-wide body: driving on
    passes it, turning in place sweeps a corner (0.27 m from the centre) into it."""
    approach_only = dataclasses.replace(JACKAL_PARAMETERS, stop_margin=0.0, slowdown_time=0.0,
                                        time_before_collision=1.0)
    lidar = JACKAL.profile.lidar  # 0.12 m ahead of the centre
    seen = np.array([0.0, 0.2]) - JACKAL.lidar_origin
    ray = round((math.atan2(seen[1], seen[0]) - lidar.angle_min) / lidar.angle_increment)
    first, last = sector_rays(lidar.rays, JACKAL.sectors)
    sector = int(np.flatnonzero((first <= ray) & (ray <= last))[0])
    observation_left = sector_observation(JACKAL, (sector, float(np.linalg.norm(seen))))
    points = obstacle_points(JACKAL, observation_left)
    assert points.hit[0].any()
    forward = shield_actions(JACKAL, observation_left, np.array([[0.5, 0.0]]), approach_only)
    turn = shield_actions(JACKAL, observation_left, np.array([[0.0, 0.5]]), approach_only)
    assert forward[0].tolist() == [0.5, 0.0]
    assert 0.0 <= turn[0][1] < 0.25  # slowed to turn at most half as fast, or stopped
