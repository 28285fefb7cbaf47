"""Sensor faults the simulator injects on request (no rclpy): what a broken sensor sends.

The nodes declare one parameter per sensor, settable while running (an on-set check refuses
any other value, with the choices):

    fault_laser_<name>   mujoco_lasers' laser <name> (upper, lower, low):
        none   as built
        stop   no scan is published (the laser went silent: a cut cable, a dead head)
        nan    every range is NaN (a laser that measures nothing it can say; REP-117 keeps NaN
               for "no return", so a consumer must not take them for obstacles)
        inf    every range is +inf (REP-117's "nothing within range_max")
    fault_stereo         mujoco_stereo:
        none   as built
        freeze the pixels of the last pair rendered before the fault, published again at the
               camera's rate with new stamps (a frozen image pipeline that still says it is
               alive: only the picture's content tells)
"""
import math
from typing import Optional, Sequence

import numpy as np

LASER_FAULTS = ('none', 'stop', 'nan', 'inf')
STEREO_FAULTS = ('none', 'freeze')


def check(choices: Sequence[str]):
    """An on-set check for a fault parameter: refuses a value not among choices."""
    def reason(value) -> Optional[str]:
        if value not in choices:
            return f'must be one of {", ".join(choices)}; got {value!r}'
        return None
    return reason


def laser_ranges(fault: str, ranges: np.ndarray) -> Optional[np.ndarray]:
    """The ranges [m] a laser with `fault` publishes for the true `ranges`; None: nothing."""
    if fault == 'none':
        return ranges
    if fault == 'stop':
        return None
    if fault == 'nan':
        return np.full_like(ranges, math.nan)
    if fault == 'inf':
        return np.full_like(ranges, math.inf)
    raise ValueError(f'unknown laser fault {fault!r} (one of {", ".join(LASER_FAULTS)})')


class StereoFreeze:
    """Holds the last good pair; while frozen, hands it out instead of the new one."""

    def __init__(self):
        self.fault = 'none'
        self._held = None   # (left, right) as rendered before the fault

    def set(self, fault: str) -> None:
        if fault not in STEREO_FAULTS:
            raise ValueError(f'unknown stereo fault {fault!r} (one of '
                             f'{", ".join(STEREO_FAULTS)})')
        self.fault = fault

    def pair(self, left: np.ndarray, right: np.ndarray):
        """The pair to publish for a new render (left, right)."""
        if self.fault == 'freeze' and self._held is not None:
            return self._held
        self._held = (left, right)
        return left, right
