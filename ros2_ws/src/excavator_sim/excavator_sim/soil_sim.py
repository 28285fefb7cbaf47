"""The soil in the MuJoCo scene: a pile that the bucket digs and a bed that keeps what it gets.

Material lives in one of three forms, and moves between them without loss (soil.py):
- the pile and the load in the bed are height fields (MuJoCo hfield geoms: the lasers and the
  physics see them; only the particles collide with them, so the bucket cuts through);
- what the bucket has cut and carries, and what falls from it, are the scene's particles;
- a free particle at rest for SoilConfig.rest_time merges into the field below it (the bed, or
  the pile's, whether it lies on the pile or on particles at rest on it), or, outside both
  fields, into the spill account (its place is kept: spill_events); one that touches the
  bucket, or a particle in it, is not at rest, whatever its speed: it rides on the bucket, and
  leaves with it. A merged particle is then parked (under the ground,
  no contacts, gravity compensated, so that it costs no contacts and cannot wake the site) until
  a cut needs it again. So the contacts do not grow as the bed fills.

A cut (soil.HeightField.cut, the bucket's box) turns the soil it sweeps into the bucket's
account; whole particles are drawn from it into free places of the bucket's cavity, moving with
the bucket. The soil resists the cutting edge after the fundamental earthmoving equation
(soil.earthmoving_force), applied at the tip against its motion: a cut too deep stalls against
the machine's effort limits.

The accounts (kg): pile = the pile field; bucket = particles in the cavity + the cut not yet drawn
as particles (less than one particle's mass); truck = the bed field + particles in the bed;
spilled = the spill account + particles at rest elsewhere; in flight = the other free particles.
Their sum is the total in every step.
"""
from collections import deque
import math
from typing import Deque, Dict, Tuple

from excavator_common.heightfield import (BUCKET_CUT_BOX, BUCKET_EDGE_WIDTH, BUCKET_TIP,
                                          cut_depth)
import mujoco
import numpy as np

from .sensors import SURFACE_GROUP
from .soil import earthmoving_force, HeightField, make_pile, SoilConfig

# The bucket's volume in the bucket frame [m]: the box that cuts (excavator_common's, the one
# the planner predicts a dig's fill with).
BUCKET_BOX = BUCKET_CUT_BOX
BUCKET_WIDTH = BUCKET_EDGE_WIDTH  # [m] the cutting edge
TIP = np.array(BUCKET_TIP)  # [m] the cutting edge's middle in the bucket frame (bucket_tip)
# The bed's field in the truck frame: inside the walls (BED_INSIDE) less half a cell, on the floor.
BED_HALF = (2.55, 1.10)  # [m]
SPILL_EVENTS = 1000  # spill merges kept with their place (SoilSim.spill_events)
BED_FLOOR = 1.45         # [m]
PILE_TOP = 4.0           # [m] the highest surface the pile's hfield shows
BED_TOP = 2.0            # [m] above the floor, the bed's
_PARKED_Z = -60.0        # [m] where parked particles wait (below the obstacles' slots)
_MERGE_EVERY = 50        # steps between merge passes (0.1 s at 2 ms)
_RELAX_EVERY = 10        # steps between relaxations of the pile around the bucket
_SOIL_BITS = 2           # contype/conaffinity bit that the fields and the particles share
# [m] the bucket box's farthest corner from the pivot: beyond it the bucket cannot touch the pile.
REACH = float(np.linalg.norm([BUCKET_BOX[0][1], BUCKET_BOX[1][1], BUCKET_BOX[2][1]]))


class SoilSim:
    """Soil for one Scene. The Scene calls add_to_spec before compiling, bind after, reset() in
    its reset and step() after every physics step."""

    def __init__(self, scene, cfg: SoilConfig):
        cfg.validate()
        self.scene, self.cfg = scene, cfg
        pc = scene.config
        self.particle_mass = float(pc.particle_mass)
        self.radius = float(pc.particle_radius)
        # A heaped bucket's, and a fifth more for those still falling or settling in the bed
        # when the next cut draws (they merge within rest_time of coming to rest).
        need = int(math.ceil(1.2 * cfg.bucket_capacity / self.particle_mass))
        if pc.n_particles < need:
            raise ValueError(
                f'soil needs at least {need} particles (a heaped bucket of '
                f'{cfg.bucket_capacity:.0f} kg at {self.particle_mass:.0f} kg each, and a fifth '
                f'more); n_particles is {pc.n_particles}')
        self.pile = make_pile(cfg)
        nx = int(round(2 * BED_HALF[0] / cfg.cell)) + 1
        ny = int(round(2 * BED_HALF[1] / cfg.cell)) + 1
        self.bed = HeightField(-BED_HALF[0], -BED_HALF[1], nx, ny, cfg.cell, cfg.density,
                               base=BED_FLOOR)
        self.total = self.pile.total()
        self.spill = 0.0      # [kg] merged on bare ground
        # Where each merged spill came to rest: (sim time [s], x, y, z [m] world, why), the
        # newest SPILL_EVENTS (the simulator logs them: what a user asks of a spill).
        self.spill_events: Deque[Tuple[float, float, float, float, str]] = deque(
            maxlen=SPILL_EVENTS)
        self.spill_count = 0  # spill merges since the reset (the events kept are the newest)
        self.pending = 0.0    # [kg] cut into the bucket, not yet a particle
        self.pushed = 0.0     # [kg] pushed aside so far (a flow: the same soil again and again)
        self.cut_total = 0.0  # [kg] taken into the bucket, so far
        self.force = np.zeros(3)  # [N] the soil's resistance on the tip, last step
        self.depth = 0.0          # [m] the cut's depth at the tip, last step
        self._forcing = False     # the resistance is applied (xfrc_applied on the bucket)
        self._pile_top = math.inf  # [m] the pile's highest surface (_upload keeps it)
        self._in_bucket_count = 0  # particles in the bucket (merge passes) plus those drawn since
        self.version = 0  # counts the changes of the fields' heights (renderers upload them)

    # --- model ----------------------------------------------------------------------------------
    def add_to_spec(self, spec) -> None:
        cfg = self.cfg
        half = cfg.pile_half_size
        spec.add_hfield(name='pile', nrow=self.pile.ny, ncol=self.pile.nx,
                        size=[half, half, PILE_TOP, 0.05],
                        userdata=[0.0] * (self.pile.ny * self.pile.nx))
        spec.add_hfield(name='bed_soil', nrow=self.bed.ny, ncol=self.bed.nx,
                        size=[BED_HALF[0], BED_HALF[1], BED_TOP, 0.01],
                        userdata=[0.0] * (self.bed.ny * self.bed.nx))
        # A fine random texture, as on the truck, gives the stereo matcher something to match.
        spec.add_texture(name='soil_tex', type=mujoco.mjtTexture.mjTEXTURE_2D,
                         builtin=mujoco.mjtBuiltin.mjBUILTIN_FLAT, rgb1=[0.50, 0.40, 0.28],
                         width=256, height=256, mark=mujoco.mjtMark.mjMARK_RANDOM,
                         random=0.3, markrgb=[0.25, 0.2, 0.14])
        mat = spec.add_material(name='soil_mat', texrepeat=[6.0, 6.0])
        mat.textures[mujoco.mjtTextureRole.mjTEXROLE_RGB] = 'soil_tex'
        spec.worldbody.add_geom(
            name='pile', type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname='pile',
            pos=[cfg.pile_xy[0], cfg.pile_xy[1], 0.0], contype=_SOIL_BITS,
            conaffinity=_SOIL_BITS, friction=[0.9, 0.005, 0.0001], material='soil_mat',
            group=SURFACE_GROUP)
        spec.body('truck').add_geom(
            name='bed_soil', type=mujoco.mjtGeom.mjGEOM_HFIELD, hfieldname='bed_soil',
            pos=[0.0, 0.0, BED_FLOOR], contype=_SOIL_BITS, conaffinity=_SOIL_BITS,
            friction=[0.9, 0.005, 0.0001], material='soil_mat', group=SURFACE_GROUP)
        for i in range(self.scene.config.n_particles):
            spec.body(f'particle_{i}').gravcomp = 1.0  # parked ones float; free ones get 0
            geom = spec.geom(f'particle_{i}')
            geom.contype = 1 | _SOIL_BITS
            geom.conaffinity = 1 | _SOIL_BITS

    def bind(self) -> None:
        m = self.scene.model
        self._pile_adr = int(m.hfield_adr[m.hfield('pile').id])
        self._bed_adr = int(m.hfield_adr[m.hfield('bed_soil').id])
        self._geoms = np.array([m.geom(f'particle_{i}').id
                                for i in range(self.scene.config.n_particles)], dtype=int)
        self._tip_site = m.site('bucket_tip').id
        n = len(self._geoms)
        self.parked = np.zeros(n, dtype=bool)
        self._rest = np.zeros(n, dtype=int)   # merge passes at rest, per particle
        self._steps = 0
        r = self.radius * 1.05
        spacing = 2.05 * self.radius
        (x0, x1), (y0, y1), (z0, z1) = BUCKET_BOX
        # The cavity's places for drawn particles, the shell's first (as Scene._fill_bucket).
        (cx0, cx1), (cy0, cy1), (cz0, cz1) = ((0.12, 1.49), (-0.56, 0.56), (0.0, 0.80))
        self._slots = np.array([(x, y, z)
                                for z in np.arange(cz1 - r, cz0 + r, -spacing)
                                for x in np.arange(cx0 + r, cx1 - r, spacing)
                                for y in np.arange(cy0 + r, cy1 - r + 1e-9, spacing)])
        self._upload()

    # --- state ----------------------------------------------------------------------------------
    def reset(self, keep: int = 0) -> None:
        """Restore the pile, empty the bed and the accounts, and park every particle but the
        first `keep` (the ones the scene filled the bucket with)."""
        self.pile = make_pile(self.cfg)
        self.bed.mass[:] = 0.0
        self.spill = self.pending = self.pushed = self.cut_total = 0.0
        self.spill_events.clear()
        self.spill_count = 0
        self.force[:] = 0.0
        self.depth = 0.0
        self.parked[:] = False
        self._rest[:] = 0
        self._steps = 0
        for k in range(keep, len(self.parked)):
            self._park(k)
        for k in range(keep):
            self._free(k)
        self.total = self.pile.total() + keep * self.particle_mass
        self._upload()

    def _park(self, k: int) -> None:
        s, m, d = self.scene, self.scene.model, self.scene.data
        adr, dof = s.particle_qadr[k], s.particle_dadr[k]
        d.qpos[adr:adr + 3] = (-30.0 + 0.5 * (k % 20), -30.0 + 0.5 * (k // 20), _PARKED_Z)
        d.qvel[dof:dof + 3] = 0.0
        m.geom_contype[self._geoms[k]] = 0
        m.geom_conaffinity[self._geoms[k]] = 0
        m.body_gravcomp[s.particle_bodies[k]] = 1.0
        m.geom_rgba[self._geoms[k], 3] = 0.0   # not drawn: a hidden sphere still costs a render
        self.parked[k] = True
        self._rest[k] = 0

    def _free(self, k: int) -> None:
        s, m = self.scene, self.scene.model
        m.geom_contype[self._geoms[k]] = 1 | _SOIL_BITS
        m.geom_conaffinity[self._geoms[k]] = 1 | _SOIL_BITS
        m.body_gravcomp[s.particle_bodies[k]] = 0.0
        m.geom_rgba[self._geoms[k], 3] = 1.0
        self.parked[k] = False
        self._rest[k] = 0

    def _upload(self, pile: bool = True, bed: bool = True) -> None:
        """Write the fields into the model's hfield data (normalised heights)."""
        self.version += 1
        data = self.scene.model.hfield_data
        if pile:
            h = np.clip(self.pile.heights() / PILE_TOP, 0.0, 1.0).ravel()
            data[self._pile_adr:self._pile_adr + h.size] = h
            self._pile_top = self.pile.base + float(self.pile.mass.max()) / self.pile.kg_per_m
        if bed:
            h = np.clip(self.bed.heights() / BED_TOP, 0.0, 1.0).ravel()
            data[self._bed_adr:self._bed_adr + h.size] = h

    # --- the lasers (sensors.PlanarLaser.surfaces) ---------------------------------------------
    def ray_hits(self, origin: np.ndarray, dirs: np.ndarray, range_max: float) -> np.ndarray:
        """Distances [m] along rays (dirs (N, 3), unit) from `origin` to the soil's surfaces
        (the pile, the bed's load); inf where none is hit within range_max. The rays march
        over each field's cells (half a cell a step) and stop at the first column as high as
        the ray there (a surface between two samples is found at the later one)."""
        out = np.full(len(dirs), np.inf)
        s = self.scene
        tx, ty, tyaw = s.truck_pose()
        for field, (fx, fy, fyaw), zmax in ((self.pile, (0.0, 0.0, 0.0), self._pile_top),
                                            (self.bed, (tx, ty, tyaw), None)):
            top = zmax if zmax is not None else \
                field.base + float(field.mass.max()) / field.kg_per_m
            c, sn = math.cos(fyaw), math.sin(fyaw)
            ox, oy = c * (origin[0] - fx) + sn * (origin[1] - fy), \
                -sn * (origin[0] - fx) + c * (origin[1] - fy)
            dx, dy = c * dirs[:, 0] + sn * dirs[:, 1], -sn * dirs[:, 0] + c * dirs[:, 1]
            dz = dirs[:, 2]
            # Only rays that can be below the field's top somewhere within range.
            low = (origin[2] <= top) | (dz < 0.0)
            x0, x1 = field.x0, field.x0 + (field.nx - 1) * field.cell
            y0, y1 = field.y0, field.y0 + (field.ny - 1) * field.cell
            if np.abs(dz).max() < 1e-6:
                # Level rays (the lasers scan parallel to the ground): only the columns as
                # high as the scan plane can be hit; march over their bounding box.
                if origin[2] < field.base:
                    continue   # under the field's floor (the truck's body is MuJoCo's)
                high = field.mass >= (origin[2] - field.base) * field.kg_per_m
                if not high.any():
                    continue
                jj, ii = np.nonzero(high)
                h = field.cell
                x0, x1 = field.x0 + h * (ii.min() - 1), field.x0 + h * (ii.max() + 1)
                y0, y1 = field.y0 + h * (jj.min() - 1), field.y0 + h * (jj.max() + 1)
            with np.errstate(divide='ignore', invalid='ignore'):
                tx0, tx1 = (x0 - ox) / dx, (x1 - ox) / dx
                ty0, ty1 = (y0 - oy) / dy, (y1 - oy) / dy
            t_in = np.maximum(np.fmin(np.minimum(tx0, tx1), np.inf), np.minimum(ty0, ty1))
            t_out = np.minimum(np.maximum(tx0, tx1), np.maximum(ty0, ty1))
            t_in = np.nan_to_num(t_in, nan=-np.inf)
            t_out = np.nan_to_num(t_out, nan=np.inf)
            t_in = np.maximum(t_in, 0.0)
            t_out = np.minimum(t_out, range_max)
            rays = np.flatnonzero(low & (t_out > t_in))
            if not len(rays):
                continue
            step = 0.5 * field.cell
            n = int(math.ceil(float((t_out[rays] - t_in[rays]).max()) / step)) + 1
            t = t_in[rays, None] + step * np.arange(n)[None, :]
            inside = t <= t_out[rays, None]
            px = ox + dx[rays, None] * t
            py = oy + dy[rays, None] * t
            pz = origin[2] + dz[rays, None] * t
            i = np.clip(np.rint((px - field.x0) / field.cell).astype(int), 0, field.nx - 1)
            j = np.clip(np.rint((py - field.y0) / field.cell).astype(int), 0, field.ny - 1)
            surface = field.base + field.mass[j, i] / field.kg_per_m
            hit = inside & (field.mass[j, i] > 0.0) & (surface >= pz) & (pz >= field.base)
            any_hit = hit.any(axis=1)
            first = np.argmax(hit, axis=1)
            d = np.where(any_hit, t[np.arange(len(rays)), first], np.inf)
            out[rays] = np.minimum(out[rays], d)
        return out

    # --- the render state (Scene.state_vector) -------------------------------------------------
    _HEAD = 8  # pile x, y, half size, cell, pile nx, ny, bed nx, ny

    def render_block(self) -> np.ndarray:
        """What another process needs to show the soil: the pile's grid and both fields'
        heights [m]."""
        p, b = self.pile, self.bed
        head = [self.cfg.pile_xy[0], self.cfg.pile_xy[1], self.cfg.pile_half_size, self.cfg.cell,
                p.nx, p.ny, b.nx, b.ny]
        return np.concatenate((head, p.heights().ravel(), b.heights().ravel()))

    @staticmethod
    def block_geometry(block: np.ndarray) -> Tuple[float, float, float, float]:
        """(pile x, y, half size, cell) [m] of a render block."""
        if block.size < SoilSim._HEAD:
            raise ValueError(f'soil block of {block.size} values: too short')
        return float(block[0]), float(block[1]), float(block[2]), float(block[3])

    def apply_render_block(self, block: np.ndarray) -> None:
        """Show the soil of a render block (the fields' heights; the accounts are not kept)."""
        p, b = self.pile, self.bed
        head = (p.nx, p.ny, b.nx, b.ny)
        got = tuple(int(v) for v in block[4:self._HEAD])
        size = self._HEAD + p.nx * p.ny + b.nx * b.ny
        if got != head or block.size != size:
            raise ValueError(f'soil block for grids {got} ({block.size} values); this scene has '
                             f'{head} ({size}): a different pile_half_size or cell')
        k = self._HEAD + p.nx * p.ny
        p.mass = block[self._HEAD:k].reshape(p.ny, p.nx) * p.kg_per_m
        b.mass = block[k:].reshape(b.ny, b.nx) * b.kg_per_m
        self._upload()

    def show_parked(self) -> None:
        """In a scene that only shows another's state (render, stereo): hide the particles
        parked under the ground (their spheres cost a render each, drawn or not in view)."""
        z = self.scene.particle_positions()[:, 2]
        self.scene.model.geom_rgba[self._geoms, 3] = np.where(z < _PARKED_Z + 5.0, 0.0, 1.0)

    # --- the step -------------------------------------------------------------------------------
    def step(self) -> None:
        """After one physics step: cut, resist, draw particles; now and then merge and relax."""
        s, m, d = self.scene, self.scene.model, self.scene.data
        b = s.bucket_body
        pivot = d.xpos[b]
        cut = False
        if self._near_pile(pivot):
            rot = d.xmat[b].reshape(3, 3)
            room = self.cfg.bucket_capacity - self._bucket_mass_estimate()
            vel = np.zeros(6)
            mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_SITE, self._tip_site, vel, 0)
            self._tip_vel = vel[3:]
            speed = float(np.linalg.norm(self._tip_vel))
            # Scoop: how much the tip moves out of the mouth's side (the mouth faces local -z).
            scoop = float(-rot[:, 2] @ self._tip_vel) / speed if speed > 1e-6 else 0.0
            taken, pushed, _ = self.pile.cut(pivot, rot, BUCKET_BOX, room,
                                             margin=0.5 * self.cfg.cell, scoop=scoop)
            cut = taken > 0.0 or pushed > 0.0
            if cut:
                self.pending += taken
                self.cut_total += taken
                self.pushed += pushed
            self._resist(pivot, rot)
            if self.pending >= self.particle_mass:
                self._draw(pivot, rot)
        elif self._forcing:
            d.xfrc_applied[b] = 0.0
            self.force[:] = 0.0
            self.depth = 0.0
            self._forcing = False
        self._steps += 1
        if cut and self._steps % _RELAX_EVERY == 0:
            self._relax_near(pivot)
        bed = False
        if self._steps % _MERGE_EVERY == 0:
            merged_pile, bed = self._merge()
            cut |= merged_pile
        if cut or bed:
            self._upload(pile=cut, bed=bed)

    def _near_pile(self, pivot: np.ndarray) -> bool:
        """Whether the bucket (within REACH of its pivot) may touch the pile: a cheap test
        that skips the soil's work while the bucket is away from it."""
        p = self.pile
        return (pivot[2] - REACH <= self._pile_top
                and p.x0 - REACH <= pivot[0] <= p.x0 + (p.nx - 1) * p.cell + REACH
                and p.y0 - REACH <= pivot[1] <= p.y0 + (p.ny - 1) * p.cell + REACH)

    def _bucket_mass_estimate(self) -> float:
        """What the bucket holds [kg]: the undrawn cut plus the particles drawn into it since
        they were last free (counted by position only on merge passes; between them, the drawn
        ones are counted as in it)."""
        return self.pending + self._in_bucket_count * self.particle_mass

    def _resist(self, pivot: np.ndarray, rot: np.ndarray) -> None:
        """The earthmoving equation's force at the tip, against the tip's motion through soil."""
        s, m, d = self.scene, self.scene.model, self.scene.data
        b = s.bucket_body
        d.xfrc_applied[b] = 0.0
        self._forcing = False
        self.force[:] = 0.0
        self.depth = 0.0
        tip = pivot + rot @ TIP
        v = self._tip_vel
        speed = float(np.linalg.norm(v))
        if speed < 1e-6:
            return
        depth = cut_depth(self.pile, pivot, rot, tip, v / speed)
        if depth <= 0.0:
            return
        f = earthmoving_force(depth, BUCKET_WIDTH, self.cfg, -float(m.opt.gravity[2]))
        f *= min(1.0, speed / self.cfg.resistance_speed)
        force = -f * v / speed
        d.xfrc_applied[b, :3] = force
        d.xfrc_applied[b, 3:] = np.cross(tip - d.xipos[b], force)
        self._forcing = True
        self.force[:] = force
        self.depth = float(depth)

    def _draw(self, pivot: np.ndarray, rot: np.ndarray) -> None:
        """Turn whole particles of the undrawn cut into particles in free places of the cavity,
        moving with the bucket."""
        s, m, d = self.scene, self.scene.model, self.scene.data
        idle = np.flatnonzero(self.parked)
        if not len(idle):
            return
        world = pivot + self._slots @ rot.T
        active = ~self.parked
        if active.any():
            pts = s.particle_positions()[active]
            near = np.linalg.norm(world[:, None, :] - pts[None, :, :], axis=2).min(axis=1)
            free = np.flatnonzero(near > 1.9 * self.radius)
        else:
            free = np.arange(len(world))
        n = min(int(self.pending // self.particle_mass), len(idle), len(free))
        if n <= 0:
            return
        b = s.bucket_body
        vel = np.zeros(6)
        mujoco.mj_objectVelocity(m, d, mujoco.mjtObj.mjOBJ_BODY, b, vel, 0)
        omega, v_com = vel[:3], vel[3:]
        com = d.xipos[b]
        for k, slot in zip(idle[:n], free[:n]):
            p = world[slot]
            self._free(k)
            adr, dof = s.particle_qadr[k], s.particle_dadr[k]
            d.qpos[adr:adr + 3] = p
            d.qvel[dof:dof + 3] = v_com + np.cross(omega, p - com)
        self.pending -= n * self.particle_mass
        self._in_bucket_count += n

    def _relax_near(self, pivot: np.ndarray) -> None:
        win = self.pile.window(pivot[0] - 3.0, pivot[0] + 3.0, pivot[1] - 3.0, pivot[1] + 3.0)
        if win is not None:
            self.pile.relax(self.cfg.repose_angle, iterations=2, region=win)

    def _merge(self) -> Tuple[bool, bool]:
        """Merge the free particles that have rested rest_time outside the bucket into the field
        under them (or the spill). Returns whether the pile and whether the bed changed."""
        s, d = self.scene, self.scene.data
        active = ~self.parked
        if not active.any():
            self._in_bucket_count = 0
            return False, False
        in_bucket, in_truck = s._payload_masks()
        self._in_bucket_count = int((in_bucket & active).sum())
        idx = s.particle_dadr[:, None] + np.arange(3)[None, :]
        speed = np.linalg.norm(d.qvel[idx], axis=1)
        # Still outside the bucket's cavity, and not riding on the bucket (Scene.riding): a
        # particle heaped above the cavity's rim, or lying on the bucket's back, is still while
        # the bucket is, and leaves with it.
        still = (active & ~in_bucket & ~s.riding(in_bucket)
                 & (speed < self.cfg.rest_speed))
        self._rest[still] += 1
        self._rest[~still] = 0
        due = np.flatnonzero(self._rest * (_MERGE_EVERY * s.model.opt.timestep)
                             >= self.cfg.rest_time - 1e-9)
        if not len(due):
            return False, False
        pts = s.particle_positions()
        tx, ty, tyaw = s.truck_pose()
        c, sn = math.cos(tyaw), math.sin(tyaw)
        pile = bed = False
        for k in due:
            x, y, z = pts[k]
            if in_truck[k]:
                lx, ly = c * (x - tx) + sn * (y - ty), -sn * (x - tx) + c * (y - ty)
                lx = min(max(lx, -BED_HALF[0]), BED_HALF[0])
                ly = min(max(ly, -BED_HALF[1]), BED_HALF[1])
                self.bed.deposit(lx, ly, self.particle_mass, self.cfg.deposit_radius)
                bed = True
            elif self.pile.contains(x, y):
                # On the pile, or on particles at rest on it (they merge in the same pass).
                self.pile.deposit(x, y, self.particle_mass, self.cfg.deposit_radius)
                pile = True
            else:
                self.spill += self.particle_mass
                self.spill_events.append((float(d.time), float(x), float(y), float(z),
                                          'off the field of the pile'))
                self.spill_count += 1
            self._park(int(k))
        if bed:
            self.bed.relax(self.cfg.repose_angle, iterations=8)
        return pile, bed

    # --- accounts -------------------------------------------------------------------------------
    def status(self) -> Dict[str, float]:
        """The masses [kg] in the pile, the bucket, the truck bed, spilled and in flight, and the
        total (their sum is the total, up to rounding)."""
        counts = self.scene.payload_status()
        pm = self.particle_mass
        out = {'pile': self.pile.total(),
               'bucket': counts['in_bucket'] * pm + self.pending,
               'truck': self.bed.total() + counts['in_truck'] * pm,
               'spilled': self.spill + counts['spilled'] * pm,
               'in_flight': counts['in_flight'] * pm}
        out['total'] = self.total
        out['truck_centre_offset'] = self.bed_centre_offset(counts)
        return out

    def bed_centre_offset(self, counts=None) -> float:
        """[m] the bed's load's centre of mass (the field's and the particles' in the bed) from
        the bed's centre, horizontally; 0 when empty."""
        s = self.scene
        b = self.bed
        gx, gy = np.meshgrid(b.xs, b.ys)
        m = b.mass
        total, mx, my = float(m.sum()), float((m * gx).sum()), float((m * gy).sum())
        _, in_truck = s._payload_masks()
        in_truck &= ~self.parked
        if in_truck.any():
            tx, ty, tyaw = s.truck_pose()
            c, sn = math.cos(tyaw), math.sin(tyaw)
            pts = s.particle_positions()[in_truck]
            dx, dy = pts[:, 0] - tx, pts[:, 1] - ty
            lx, ly = c * dx + sn * dy, -sn * dx + c * dy
            total += self.particle_mass * len(pts)
            mx += self.particle_mass * float(lx.sum())
            my += self.particle_mass * float(ly.sum())
        if total <= 0.0:
            return 0.0
        return math.hypot(mx / total, my / total)
