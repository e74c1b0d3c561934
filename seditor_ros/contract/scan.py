"""Reading a LaserScan: REP 117's conventions as Nav2's collision_monitor applies them, and
the reduction of a robot profile's scan to the sectors its editor sees. Used by the nodes
for every scan and by the profile worlds, so training reads what the robot reads."""

from __future__ import annotations

import math

import numpy as np

MAX_INVALID_RAY_SHARE = 0.5
"""Default share of a scan's rays that may be invalid (NaN, or finite outside [range_min,
range_max]: 0.0 included) before the whole scan is refused and the robot stops; fewer are
read as no return, so one bad ray never stops a robot (nodes: `max_invalid_ray_share`)."""


def ranges_from_scan(
    ranges: np.ndarray, range_min: float, range_max: float
) -> tuple[np.ndarray, int]:
    """A LaserScan's ranges read as REP 117 and Nav2's collision_monitor read them.

    Returns float32 ranges in which every ray is a distance in [range_min, range_max] or
    +inf (no return), and the number of invalid rays. Per ray: -inf (too close) is an
    obstacle at range_min; +inf is no return; NaN and finite values outside [range_min,
    range_max] (drivers send 0.0 for no return) are invalid and read as no return. The
    simulator publishes range_min 0 and range_max +inf, so its scans pass unchanged.
    """
    if not (math.isfinite(range_min) and range_min >= 0.0 and range_max >= range_min):
        raise ValueError(
            f"scan limits range_min {range_min:g} m, range_max {range_max:g} m: "
            "need 0 <= range_min <= range_max"
        )
    ranges = np.asarray(ranges, dtype=np.float32)
    too_close = ranges == -np.inf
    no_return = ranges == np.inf
    with np.errstate(invalid="ignore"):  # NaN compares false: invalid
        in_limits = (ranges >= np.float32(range_min)) & (ranges <= np.float32(range_max))
    invalid = ~(too_close | no_return | in_limits)
    cleaned = np.where(too_close, np.float32(range_min), ranges)
    cleaned[invalid] = np.inf
    return cleaned.astype(np.float32, copy=False), int(invalid.sum())


SCAN_SECTORS = 36
"""Sectors a robot profile's scan is reduced to for the editor (10° each for a 360° scan)."""


def scan_sectors(ranges: np.ndarray, sectors: int = SCAN_SECTORS) -> np.ndarray:
    """A scan read by ranges_from_scan (metres or +inf), min-pooled into `sectors` sectors.

    Sector k holds rays floor(k·n/sectors) up to floor((k+1)·n/sectors) − 1, in ray order
    (angle_min first), so every ray is in exactly one sector and sector sizes differ by at
    most one ray. Each sector is its nearest return (+inf where none): one close obstacle
    anywhere in a sector shows, whatever the scan's resolution. The profile worlds call this,
    and the nodes are to call the same function on their LaserScan.
    """
    ranges = np.asarray(ranges, dtype=np.float32)
    if ranges.ndim != 1 or len(ranges) < sectors:
        raise ValueError(f"a scan of {ranges.shape} ranges cannot fill {sectors} sectors")
    if np.isnan(ranges).any() or (ranges < 0).any():
        raise ValueError("scan_sectors takes ranges read by ranges_from_scan (no NaN, no −inf)")
    starts = (np.arange(sectors) * len(ranges)) // sectors
    return np.minimum.reduceat(ranges, starts)


def sector_rays(rays: int, sectors: int = SCAN_SECTORS) -> tuple[np.ndarray, np.ndarray]:
    """The first and the last ray index of each of scan_sectors' sectors."""
    starts = (np.arange(sectors + 1) * rays) // sectors
    return starts[:-1], starts[1:] - 1
