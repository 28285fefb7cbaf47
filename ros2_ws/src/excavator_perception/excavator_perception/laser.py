"""Planar laser scans to beams and points in base_link (no rclpy).

A scan's beam i leaves the laser's site at angle angle_min + i * angle_increment about the site's
z axis, 0 along its x axis (excavator_description: the scan plane is parallel to the ground).
Ranges follow REP-117: a finite value in [range_min, range_max] is an echo, +inf means no echo
within range_max, -inf too close to measure, NaN an invalid measurement.

Beams without an echo are kept (as +inf): they tell the truck fit where the truck is not.
"""
from dataclasses import dataclass
import math
from typing import Optional, Sequence

import numpy as np


@dataclass
class Beams:
    """One scan in base_link: every beam's direction and range, and the echoes as points."""

    stamp: float              # [s] sim time of the scan
    frame_id: str
    origin: np.ndarray        # (3,) the laser's position [m]
    dirs: np.ndarray          # (N, 3) unit beam directions
    ranges: np.ndarray        # (N,) [m]; +inf where there is no echo within range_max
    echo: np.ndarray          # (N,) bool: a usable echo

    @property
    def points(self) -> np.ndarray:
        """The echoes (M, 3) [m] in base_link."""
        return self.origin + self.dirs[self.echo] * self.ranges[self.echo, None]

    @property
    def height(self) -> float:
        """Height [m] of the scan plane above the ground (base_link z of the laser)."""
        return float(self.origin[2])


def check_scan(n_ranges: int, angle_min: float, angle_max: float, angle_increment: float,
               range_min: float, range_max: float) -> Optional[str]:
    """Return why a scan's layout is unusable, or None. The ranges themselves come next."""
    values = (angle_min, angle_max, angle_increment, range_min, range_max)
    if not all(map(math.isfinite, values)):
        return (f'non-finite scan layout: angle_min {angle_min}, angle_max {angle_max}, '
                f'angle_increment {angle_increment}, range_min {range_min}, '
                f'range_max {range_max}')
    if n_ranges == 0:
        return 'the scan has no ranges (empty ranges array)'
    if angle_increment == 0.0:
        return 'angle_increment is 0: the beams have no directions'
    expected = int(round((angle_max - angle_min) / angle_increment)) + 1
    if abs(expected - n_ranges) > 1:
        return (f'the scan has {n_ranges} ranges, but angle_min {math.degrees(angle_min):.2f} '
                f'deg to angle_max {math.degrees(angle_max):.2f} deg in steps of '
                f'{math.degrees(angle_increment):.4f} deg make {expected} beams')
    if not 0.0 <= range_min < range_max:
        return f'range_min {range_min} m and range_max {range_max} m are not 0 <= min < max'
    return None


def check_ranges(ranges: np.ndarray) -> Optional[str]:
    """Return why a scan's ranges carry no information, or None (REP-117 values)."""
    if ranges.size == 0:
        return 'the scan has no ranges (empty ranges array)'
    nan = np.isnan(ranges)
    if nan.all():
        return f'all {ranges.size} ranges are NaN (invalid): the scanner reports no measurement'
    if not np.isfinite(ranges).any():
        return (f'none of the {ranges.size} ranges is finite ({int(nan.sum())} NaN, the rest '
                'infinite): no echo within range_max; is the scanner blocked or misconfigured?')
    return None


def scan_beams(ranges: Sequence[float], angle_min: float, angle_increment: float,
               range_min: float, range_max: float, origin: np.ndarray, rot: np.ndarray,
               stamp: float = 0.0, frame_id: str = '') -> Beams:
    """Return the beams of a scan taken from a laser at `origin` with axes `rot` (base_link).

    Echoes are the finite ranges in [range_min, range_max]. Beams with +inf or a range beyond
    range_max are kept as "no echo" (+inf); NaN, -inf and ranges below range_min (invalid or
    too close: nothing is known along the beam) are dropped.
    """
    r = np.asarray(ranges, dtype=float)
    a = angle_min + np.arange(r.size) * angle_increment
    local = np.stack([np.cos(a), np.sin(a), np.zeros(r.size)], axis=1)
    dirs = local @ np.asarray(rot, dtype=float).T
    with np.errstate(invalid='ignore'):
        echo = np.isfinite(r) & (r >= range_min) & (r <= range_max)
        keep = echo | (r > range_max)
    r = np.where(echo, r, np.inf)
    return Beams(stamp, frame_id, np.asarray(origin, dtype=float).copy(), dirs[keep], r[keep],
                 echo[keep])
