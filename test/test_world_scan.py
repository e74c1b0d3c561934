"""A robot profile's lidar in the world: one real MuJoCo ray cast per scan, the profile's
geometry (ray count, field of view, mounting), range limits and near-range reading, and noise
and dropout statistics measured over many scans (not read back from the config)."""

from __future__ import annotations

import mujoco
import numpy as np
import pytest

from seditor_ros import contract
from seditor_ros.profiles import load_profile
from sim_bridge.world.scan import ProfileLidar, driver_ranges

OBSTACLES = 3
"""The geom group of the test scene's obstacles."""
BURGER, JACKAL = load_profile("turtlebot3_burger"), load_profile("jackal")


def scene(*geoms: str) -> tuple[mujoco.MjModel, mujoco.MjData]:
    body = "\n".join(geoms)
    model = mujoco.MjModel.from_xml_string(
        f'<mujoco><worldbody><geom type="plane" size="10 10 0.1"/>{body}</worldbody></mujoco>')
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def wall_ahead(face_x: float) -> str:
    """A wall across the +x direction whose near face is at x = face_x."""
    return (f'<geom type="box" pos="{face_x + 0.1} 0 0.5" size="0.1 20 0.5" '
            f'group="{OBSTACLES}"/>')


def post(x: float, y: float) -> str:
    return f'<geom type="cylinder" pos="{x} {y} 0.5" size="0.1 0.5" group="{OBSTACLES}"/>'


def test_rays_start_at_the_mount_and_cover_the_profiles_field_of_view() -> None:
    model, data = scene(wall_ahead(2.0), post(-1.0, 0.0))
    for profile in (BURGER, JACKAL):
        lidar = ProfileLidar(profile.lidar, OBSTACLES)
        distances = lidar.cast(model, data, 0.0, 0.0, 0.0).copy()
        assert distances.shape == (profile.lidar.rays,)
        ahead = int(np.argmin(np.abs(profile.lidar.angle_min
                                     + profile.lidar.angle_increment * np.arange(
                                         profile.lidar.rays))))
        assert distances[ahead] == pytest.approx(2.0 - profile.lidar.mount.x, abs=1e-6)
        # The post 1 m behind base_link: the burger's 360° scan sees it, the Jackal's 270°
        # scanner is blind there.
        behind_seen = np.isfinite(distances) & (distances < 1.5)
        assert behind_seen.any() == (profile is BURGER), profile.name
    # Turning the robot turns the scan: at yaw π/2 the wall is to the burger's right.
    distances = ProfileLidar(BURGER.lidar, OBSTACLES).cast(model, data, 0.0, 0.0, np.pi / 2)
    assert distances[270] == pytest.approx(2.0 + BURGER.lidar.mount.y, abs=1e-3)
    assert not np.isfinite(distances[180])


@pytest.mark.parametrize(("profile", "distance"), [(BURGER, 0.3), (BURGER, 2.0), (JACKAL, 5.0)])
def test_noise_and_dropout_have_the_profiles_statistics(profile, distance: float) -> None:
    """Every ray that hits the wall within range, over 2,000 scans: the readings' errors in
    units of σ(true range) are standard normal, and the share of empty rays is the dropout."""
    lidar = profile.lidar
    model, data = scene(wall_ahead(distance + lidar.mount.x))
    true = ProfileLidar(lidar, OBSTACLES).cast(model, data, 0.0, 0.0, 0.0).copy()
    # Rays whose true range lies where noise cannot push a reading past the range limits.
    sigma = lidar.noise_sigma_at(np.where(np.isfinite(true), true, 0.0))
    hits = (np.isfinite(true) & (true - 5 * sigma > lidar.range_min)
            & (true + 5 * sigma < lidar.range_max))
    assert hits.sum() >= 20
    rng = np.random.default_rng(0)
    scans = np.stack([driver_ranges(true, lidar, rng) for _ in range(2000)])[:, hits]
    returned = np.isfinite(scans)
    dropped = 1.0 - returned.mean()
    tolerance = 4 * np.sqrt(lidar.dropout * (1 - lidar.dropout) / scans.size)
    assert abs(dropped - lidar.dropout) < tolerance, dropped
    assert tolerance < lidar.dropout / 2  # enough rays to tell dropout from none
    errors = ((scans - true[hits]) / sigma[hits])[returned]
    assert abs(errors.mean()) < 4 / np.sqrt(errors.size)
    assert errors.std() == pytest.approx(1.0, rel=0.02)


def test_range_limits_read_as_the_driver_publishes_them() -> None:
    rng = np.random.default_rng(1)
    model, data = scene(wall_ahead(BURGER.lidar.range_max + 0.3))
    far = driver_ranges(ProfileLidar(BURGER.lidar, OBSTACLES).cast(model, data, 0, 0, 0),
                        BURGER.lidar, rng)
    assert np.isposinf(far).all()  # nothing within range_max: no return (REP 117)
    for profile, published in ((BURGER, 0.0), (JACKAL, -np.inf)):
        lidar = profile.lidar.model_copy(update={"dropout": 0.0})
        model, data = scene(wall_ahead(lidar.mount.x + 0.5 * lidar.range_min))
        near = driver_ranges(ProfileLidar(lidar, OBSTACLES).cast(model, data, 0, 0, 0), lidar,
                             rng)
        ahead = near[np.argmin(np.abs(lidar.angle_min + lidar.angle_increment
                                      * np.arange(lidar.rays)))]
        assert ahead == published
        # How the nodes read it (REP 117, as collision_monitor): the burger's 0.0 is no
        # return, the Jackal's -inf an obstacle at range_min.
        read, _ = contract.ranges_from_scan(np.array([published], np.float32),
                                            lidar.range_min, lidar.range_max)
        assert read[0] == (np.inf if published == 0.0 else np.float32(lidar.range_min))


def test_scan_sectors_min_pool_every_ray_into_one_sector() -> None:
    rays = JACKAL.lidar.rays
    ranges = np.full(rays, np.inf, np.float32)
    ranges[[0, 14, 15, rays - 1]] = [3.0, 2.0, 1.0, 0.5]
    sectors = contract.scan_sectors(ranges)
    assert sectors.shape == (contract.SCAN_SECTORS,)
    # 541 rays in 36 sectors of 15 or 16: rays 0 and 14 share sector 0, ray 15 starts sector 1.
    assert sectors[0] == 2.0 and sectors[1] == 1.0 and sectors[-1] == 0.5
    assert np.isposinf(sectors[2:-1]).all()
    every_ray = np.arange(rays, dtype=np.float32) + 1.0
    assert contract.scan_sectors(every_ray).min() == 1.0
    starts = contract.scan_sectors(every_ray) - 1.0
    assert np.diff(starts).min() >= 15 and np.diff(starts).max() <= 16
    with pytest.raises(ValueError, match="no NaN"):
        contract.scan_sectors(np.where(ranges == 0.5, np.nan, ranges))
