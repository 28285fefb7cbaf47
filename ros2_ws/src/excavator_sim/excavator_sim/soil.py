"""Soil as height fields: the pile the bucket digs and the load in the truck bed (numpy only).

The fields are excavator_common.heightfield.HeightField grids of soil columns whose state is mass
[kg]; every operation (the bucket's cut, the slump to the angle of repose, a deposit) moves mass
and none makes or loses it, so that pile + bucket + bed + spilled + in flight equals the total
in every step up to float rounding (test_soil.py, test_scene_soil.py). Here: the pile's
parameters and its starting shape, and the soil's resistance.

The resistance of the soil to the cutting edge follows the fundamental earthmoving equation
(Reece 1964; McKyes 1985, ch. 4):

    F = w (gamma g d^2 N_gamma + c d N_c + q d N_q)

w the blade width [m], gamma the bulk density [kg/m^3], g gravity [m/s^2], d the cut depth [m],
c the cohesion [Pa], q the surcharge [Pa], and N_gamma, N_c, N_q dimensionless factors of the
soil's friction angle, the soil-steel friction and the rake angle. For a loose cohesionless soil
(c = 0, q = 0) only the first term remains; N_gamma is a parameter (SoilConfig.n_gamma).
"""
from dataclasses import dataclass
import math
from typing import Tuple

from excavator_common import heightfield
from excavator_common.heightfield import HeightField
import numpy as np


@dataclass
class SoilConfig:
    """The pile and the soil's properties. Units: m, kg, s, rad."""

    pile_xy: Tuple[float, float] = (7.5, -1.0)   # [m] the pile's centre in the world/base frame
    pile_mass: float = 45000.0        # [kg] 3 x the truck's rated payload (at least 1.5 x): a
    #   30 t pile left only thin layers within reach for a truck's last passes (README)
    pile_height: float = 1.8          # [m] of the flat top
    density: float = 1600.0           # [kg/m^3] loose bulk density (as the particles: 1.6 t/m^3)
    repose_angle: float = math.radians(35.0)   # [rad] angle of repose of the loose soil
    pile_angle: float = math.radians(30.0)     # [rad] the starting pile's slopes (below repose)
    cell: float = 0.1                 # [m] grid spacing of the height fields
    pile_half_size: float = 4.0       # [m] the pile's field spans +-this about its centre
    n_gamma: float = 8.0              # N_gamma of the earthmoving equation (loose sand, 45 deg
    #                                   rake: McKyes 1985's charts give 5 to 15)
    cohesion: float = 0.0             # [Pa] c
    n_c: float = 0.0                  # N_c
    resistance_speed: float = 0.05    # [m/s] the resistance ramps up to full over this speed
    bucket_capacity: float = 1840.0   # [kg] heaped: 1.15 m^3 at the density (nominal 1.0 m^3)
    rest_speed: float = 0.05          # [m/s] a free particle slower than this is at rest
    rest_time: float = 0.3            # [s] at rest this long, it merges into the field below it
    deposit_radius: float = 0.25      # [m] a merged particle spreads over this radius

    def validate(self) -> None:
        for name in ('pile_height', 'density', 'cell', 'pile_half_size', 'n_gamma',
                     'resistance_speed', 'bucket_capacity', 'rest_speed', 'rest_time',
                     'deposit_radius'):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0.0:
                raise ValueError(f'soil: {name} must be a positive finite number, got {value}')
        if not math.isfinite(self.pile_mass) or self.pile_mass < 0.0:
            raise ValueError(f'soil: pile_mass must be >= 0 [kg], got {self.pile_mass}')
        if not 0.0 < self.repose_angle < math.radians(60.0):
            raise ValueError('soil: repose_angle must be in (0, 60) deg, got '
                             f'{math.degrees(self.repose_angle):.1f} deg')
        if not 0.0 < self.pile_angle <= self.repose_angle:
            raise ValueError('soil: pile_angle must be in (0, repose_angle], got '
                             f'{math.degrees(self.pile_angle):.1f} deg')
        if len(self.pile_xy) != 2 or not all(map(math.isfinite, self.pile_xy)):
            raise ValueError(f'soil: pile_xy must be 2 finite numbers [m], got {self.pile_xy}')
        if self.cohesion < 0.0 or self.n_c < 0.0:
            raise ValueError('soil: cohesion and n_c must be >= 0')
        if self.pile_mass > 0.0 and self.pile_volume_capacity() < self.pile_mass / self.density:
            raise ValueError(
                f'soil: a pile of {self.pile_mass:.0f} kg does not fit a field of '
                f'+-{self.pile_half_size} m at a {self.pile_height} m top and '
                f'{math.degrees(self.pile_angle):.0f} deg slopes; enlarge pile_half_size')

    def pile_volume_capacity(self) -> float:
        """The largest pile volume [m^3] the field holds: a frustum filling it."""
        b = self.pile_half_size - self.cell
        a = b - self.pile_height / math.tan(self.pile_angle)
        if a <= 0.0:
            return 0.0
        return math.pi * self.pile_height / 3.0 * (a * a + a * b + b * b)


def make_pile(cfg: SoilConfig) -> HeightField:
    """The starting pile: a frustum with pile_angle slopes and a flat top of pile_height, whose
    radius is chosen so that the columns hold pile_mass exactly (the last step scales)."""
    cfg.validate()
    half, cell = cfg.pile_half_size, cfg.cell
    n = int(round(2.0 * half / cell)) + 1
    field = HeightField(cfg.pile_xy[0] - half, cfg.pile_xy[1] - half, n, n, cell, cfg.density)
    if cfg.pile_mass <= 0.0:
        return field
    gx, gy = np.meshgrid(field.xs - cfg.pile_xy[0], field.ys - cfg.pile_xy[1])
    rad = np.hypot(gx, gy)
    slope = math.tan(cfg.pile_angle)

    def shape(top_radius: float) -> np.ndarray:
        return np.clip((top_radius - rad) * slope + cfg.pile_height, 0.0, cfg.pile_height)

    target = cfg.pile_mass / field.kg_per_m  # the sum of the heights [m]
    lo, hi = -cfg.pile_height / slope, half
    for _ in range(60):  # bisection on the flat top's radius
        mid = 0.5 * (lo + hi)
        if shape(mid).sum() < target:
            lo = mid
        else:
            hi = mid
    h = shape(hi)
    h[0, :] = h[-1, :] = h[:, 0] = h[:, -1] = 0.0  # the field's edge stays on the ground
    field.mass = h * (target / h.sum()) * field.kg_per_m
    return field


def earthmoving_force(depth: float, width: float, cfg: SoilConfig, g: float = 9.81) -> float:
    """The fundamental earthmoving equation's resistance [N] of a cut `depth` [m] deep and
    `width` [m] wide with this soil (excavator_common.heightfield.earthmoving_force)."""
    return heightfield.earthmoving_force(depth, width, cfg.density, cfg.n_gamma, cfg.cohesion,
                                         cfg.n_c, g)
