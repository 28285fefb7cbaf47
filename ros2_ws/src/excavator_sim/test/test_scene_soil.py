"""The soil in the real MuJoCo scene (no ROS): a dig, a swing and a dump under a joint PD, the
masses accounted for in every step."""
import math

from excavator_description.kinematics import ExcavatorKinematics
from excavator_sim.scene import Scene, SceneConfig
from excavator_sim.soil import SoilConfig
import mujoco
import numpy as np
import pytest

PILE = (9.5, -1.5)
PILE_KG = 30000.0   # [kg] the pile these digs were written for (the default is 45 t)
N_PARTICLES = 150
KP = np.array([4e5, 3e6, 1.5e6, 4e5])   # [N m/rad] a stiff joint PD with gravity compensation
KD = np.array([2e5, 1e6, 4e5, 1e5])     # [N m s/rad]


@pytest.fixture(scope='module')
def kin():
    return ExcavatorKinematics()


@pytest.fixture(scope='module')
def scene():
    return Scene(SceneConfig(n_particles=N_PARTICLES, fill=False,
                             soil=SoilConfig(pile_xy=PILE, pile_half_size=4.5,
                                             pile_mass=PILE_KG)))


def _radial(scene, r):
    phi = math.atan2(PILE[1], PILE[0])
    return r * math.cos(phi), r * math.sin(phi), phi


def _tip_to_pivot(scene, r, z, q):
    """The pivot target [x, y, z, q] that puts the bucket's tip (1.5 m out along its chord) at
    radius r and height z on the line from the swing axis to the pile's centre."""
    x, y, phi = _radial(scene, r - 1.5 * math.cos(q))
    return np.array([x, y, z + 1.5 * math.sin(q), q])


def _dig_waypoints(scene, kin, depth, face=8.0, drag=1.8):
    """Joint waypoints of a dig: above the face, into it `depth` [m] below the surface at the
    tip, dragged `drag` [m] towards the machine along the face, curled, lifted out."""
    def surface(r):
        x, y, _ = _radial(scene, r)
        return scene.soil.pile.surface(x, y)
    tips = [(face, surface(face) + 0.6, 1.2), (face, surface(face) - depth, 1.2),
            (face - drag, surface(face - drag) - depth, 1.7),
            (face - drag - 0.2, surface(face - drag) + 0.2, 2.7)]
    targets = [np.array([6.3 * math.cos(_radial(scene, 1)[2]),
                         6.3 * math.sin(_radial(scene, 1)[2]), 3.2, 2.2])]
    targets += [_tip_to_pivot(scene, *t) for t in tips]
    targets.append(np.array([*_radial(scene, 6.3)[:2], 3.0, 3.1]))
    q, out = scene.joint_state()[0], []
    for target in targets:
        res = kin.ik(target, q)
        assert res.success, res.reason
        q = res.q
        out.append(q)
    return out


def _drive(scene, qa, qb, duration, each_step=None):
    """Move the joints from qa to qb over `duration` [s] of sim time (a smoothstep) under a PD
    with gravity compensation; call each_step() after every physics step."""
    d = scene.data
    n = int(round(duration / scene.model.opt.timestep))
    for k in range(n):
        s = (k + 1) / n
        s = s * s * (3.0 - 2.0 * s)
        q, qd, _ = scene.joint_state()
        tau = KP * (qa + (qb - qa) * s - q) - KD * qd + d.qfrc_bias[scene.dadr]
        scene.set_command(tau)
        scene.step(1)
        if each_step is not None:
            each_step()


def _dig(scene, kin, depth, each_step=None, durations=(2.0, 2.0, 3.0, 2.0, 2.0, 2.0),
         reset=True):
    if reset:
        scene.reset()
    path = [scene.joint_state()[0]] + _dig_waypoints(scene, kin, depth)
    for qa, qb, t in zip(path[:-1], path[1:], durations):
        _drive(scene, qa, qb, t, each_step)
    return path[-1]


def _sum(status):
    return sum(status[k] for k in ('pile', 'bucket', 'truck', 'spilled', 'in_flight'))


def test_mass_is_conserved_in_every_step_of_a_dig_swing_and_dump(scene, kin):
    worst = [0.0]

    def check():
        st = scene.soil.status()
        worst[0] = max(worst[0], abs(_sum(st) - st['total']))
    q = _dig(scene, kin, 0.0, check)
    dug = scene.soil.status()['bucket']
    assert dug > 1000.0, f'the dig took only {dug:.0f} kg into the bucket'
    # Swing over the bed (the default truck, at (1, 6)) and dump.
    carry = kin.ik(np.array([0.9, 5.4, 4.6, 2.9]), q)
    dump = kin.ik(np.array([0.9, 5.4, 4.6, 0.4]), carry.q)
    assert carry.success and dump.success
    _drive(scene, q, carry.q, 4.0, check)
    _drive(scene, carry.q, dump.q, 2.0, check)
    _drive(scene, dump.q, dump.q, 3.0, check)
    st = scene.soil.status()
    total = scene.soil.total
    assert total == pytest.approx(PILE_KG)
    assert worst[0] < 1e-6 * total, f'the accounts missed the total by {worst[0]} kg'
    # The dump reached the bed, and what came to rest there merged into its height field.
    assert st['truck'] > 0.6 * dug
    assert scene.soil.bed.total() > 0.5 * dug
    assert 0.0 <= st['truck_centre_offset'] < 1.5   # the dump went near the bed's middle
    assert st['pile'] + st['bucket'] + st['truck'] + st['spilled'] + st['in_flight'] == \
        pytest.approx(total, rel=1e-9)


def test_a_shallower_cut_fills_the_bucket_less(scene, kin):
    fills = []
    for depth in (-0.4, -0.25, 0.0):
        _dig(scene, kin, depth)
        fills.append(scene.soil.status()['bucket'])
    assert fills[0] < fills[1] < fills[2], fills
    assert fills[0] < 0.5 * scene.soil.cfg.bucket_capacity
    assert fills[2] > 0.85 * scene.soil.cfg.bucket_capacity


def test_a_cut_too_deep_stalls_against_the_effort_limits(scene, kin):
    """Dragged 0.8 m below the surface, the soil's resistance reaches the machine's limits: the
    efforts saturate and the bucket falls behind the drag."""
    scene.reset()
    path = [scene.joint_state()[0]] + _dig_waypoints(scene, kin, 0.8)
    saturated, force = [0], [0.0]

    def watch():
        tau = scene.joint_state()[2]
        if np.abs(tau / scene.effort_limit).max() > 0.999:
            saturated[0] += 1
        force[0] = max(force[0], float(np.linalg.norm(scene.soil.force)))
    # To the start, above the face, into it, and the drag.
    for qa, qb, t in zip(path[:4], path[1:5], (2.0, 2.0, 2.0, 3.0)):
        _drive(scene, qa, qb, t, watch)
    reached = kin.fk(scene.joint_state()[0])
    aimed = kin.fk(path[4])
    assert saturated[0] * scene.model.opt.timestep > 0.5, 'the efforts never saturated'
    assert force[0] > 40000.0
    assert np.linalg.norm(reached[:3] - aimed[:3]) > 0.3, 'the deep drag did not stall'
    # Shallow, the same drag follows its path.
    scene.reset()
    path = [scene.joint_state()[0]] + _dig_waypoints(scene, kin, -0.25)
    for qa, qb, t in zip(path[:4], path[1:5], (2.0, 2.0, 2.0, 3.0)):
        _drive(scene, qa, qb, t)
    assert np.linalg.norm(kin.fk(scene.joint_state()[0])[:3] - kin.fk(path[4])[:3]) < 0.15


def test_reset_restores_the_pile_and_empties_the_bed(scene, kin):
    _dig(scene, kin, 0.0)
    assert scene.soil.status()['pile'] < 29000.0
    scene.reset()
    st = scene.soil.status()
    assert st['pile'] == pytest.approx(PILE_KG)
    assert st['bucket'] == st['truck'] == st['spilled'] == st['in_flight'] == 0.0
    assert scene.soil.parked.all()
    assert scene.payload_status()['total'] == 0


def test_the_pile_is_solid_to_rays_and_to_particles_but_not_to_the_bucket(scene):
    """The lasers cast rays into the model: they see the pile's surface. The machine passes
    through it (the cut is the soil model's, not a contact)."""
    scene.reset()
    m, d = scene.model, scene.data
    x, y = PILE
    geom = np.zeros(1, dtype=np.int32)
    dist = mujoco.mj_ray(m, d, np.array([x, y, 10.0]), np.array([0.0, 0.0, -1.0]), None, 1, -1,
                         geom)
    assert m.geom(int(geom[0])).name == 'pile'
    assert 10.0 - dist == pytest.approx(scene.soil.pile.surface(x, y), abs=0.02)
    pile = m.geom('pile').id
    bucket = scene.bucket_geoms[0]
    assert not (m.geom_contype[pile] & m.geom_conaffinity[bucket]
                or m.geom_contype[bucket] & m.geom_conaffinity[pile])
    p = scene.soil._geoms[0]
    scene.soil._free(0)
    assert m.geom_contype[p] & m.geom_conaffinity[pile]
    scene.reset()


def test_parked_particles_make_no_contacts_and_let_the_site_sleep(scene):
    scene.reset()
    scene.step(int(0.5 / scene.model.opt.timestep))
    assert scene.data.ncon < 60  # the machine on the ground; none of the parked particles
    assert scene.asleep


def test_too_few_particles_for_the_soil_are_refused_with_the_number():
    with pytest.raises(ValueError, match='at least 138 particles'):
        Scene(SceneConfig(n_particles=100, fill=False, soil=SoilConfig(pile_xy=PILE)))


def test_the_render_state_carries_the_soil_to_another_scene(scene, kin):
    """state_vector() with soil ends with the fields' heights; scene_for_state builds a scene with
    the same pile and shows them; a state without soil still parses as before."""
    from excavator_sim.scene import scene_for_state, split_soil, state_layout
    _dig(scene, kin, 0.0)
    state = scene.state_vector()
    assert state_layout(state) == (N_PARTICLES, scene.config.max_obstacles)
    other = scene_for_state(state)
    assert other.soil.cfg.pile_xy == PILE
    other.apply_state_vector(state)
    np.testing.assert_allclose(other.soil.pile.heights(), scene.soil.pile.heights())
    np.testing.assert_allclose(other.model.hfield_data, scene.model.hfield_data)
    np.testing.assert_allclose(other.particle_positions(), scene.particle_positions())
    plain = Scene(SceneConfig(n_particles=3, settle_time=0.0))
    old = plain.state_vector()
    assert split_soil(old)[1] is None and state_layout(old) == (3, plain.config.max_obstacles)
    with pytest.raises(ValueError, match='holds soil; this scene has none'):
        Scene(SceneConfig(n_particles=N_PARTICLES, settle_time=0.0)).apply_state_vector(state)


def test_the_lasers_march_the_soil_and_find_what_ray_casting_finds(scene):
    """The lasers leave the height fields out of mj_multiRay (too slow over them) and march
    them instead (SoilSim.ray_hits): the same echoes, to a cell's slope, on the pile and on a
    load in the bed."""
    from excavator_sim.sensors import LaserConfig, PlanarLaser
    scene.reset()
    scene.soil.bed.deposit(0.0, 0.0, 8000.0, 1.5)
    scene.soil.bed.relax(0.6, 100)
    scene.soil._upload()
    for name in ('laser_low', 'laser_lower', 'laser_upper'):
        cast = PlanarLaser(scene.model, name, LaserConfig(noise_std=0.0))
        marched = PlanarLaser(scene.model, name, LaserConfig(noise_std=0.0))
        marched.surfaces = scene.soil.ray_hits
        a, b = cast.scan(scene.data), marched.scan(scene.data)
        assert (np.isfinite(a) == np.isfinite(b)).mean() > 0.995
        both = np.isfinite(a) & np.isfinite(b)
        err = np.abs(a[both] - b[both])
        assert np.median(err) < 0.01 and np.percentile(err, 98) < 0.15, name
    # The low laser (1.1 m up) sees the pile.
    low = PlanarLaser(scene.model, 'laser_low', LaserConfig(noise_std=0.0))
    low.surfaces = scene.soil.ray_hits
    r = low.scan(scene.data)
    assert np.isfinite(r).sum() > 100
    scene.reset()


def test_a_spill_is_recorded_with_where_it_came_to_rest(scene):
    """A particle at rest on bare ground, or on the machine's tracks, merges into the spill
    account, and its place and why are recorded (the simulator logs them); one at rest on the
    pile, or on a particle at rest on the pile, merges into the pile."""
    scene.reset()
    soil = scene.soil
    soil.reset(keep=4)
    pm, r = soil.particle_mass, soil.radius
    pile0 = soil.pile.total()
    d = scene.data
    top = soil.pile.surface(*PILE) + r + 0.002
    places = [(2.0, -6.0, r + 0.002),                     # bare ground, off the pile's field
              (PILE[0], PILE[1], top),                    # on the pile's flat top
              (PILE[0], PILE[1], top + 2.0 * r + 0.002),  # on that particle
              (1.5, 1.15, 0.9 + r + 0.002)]               # on the left track's top
    for k, place in enumerate(places):
        d.qpos[scene.particle_qadr[k]:scene.particle_qadr[k] + 3] = place
    mujoco.mj_forward(scene.model, d)
    scene.set_command(np.zeros(4))
    scene.step(int(round(3.0 * soil.cfg.rest_time / scene.model.opt.timestep)) + 100)
    assert soil.parked[:4].all(), 'the particles at rest were not merged'
    assert soil.spill_count == 2 and soil.spill == pytest.approx(2.0 * pm)
    events = sorted(soil.spill_events, key=lambda e: e[1])
    for (t, x, y, z, why), k in zip(events, (3, 0)):
        assert (x, y) == pytest.approx(places[k][:2], abs=0.05), (k, x, y)
        assert z < places[k][2] and why == 'off the field of the pile'
        assert 0.0 < t <= d.time
    assert soil.pile.total() == pytest.approx(pile0 + 2.0 * pm)
    soil.reset()
    assert soil.spill_count == 0 and not soil.spill_events


def test_a_particle_touching_the_bucket_rides_on_it(scene):
    """Carried, not at rest, not spilled: a particle that touches the bucket, and one that
    touches a particle in the bucket's cavity (Scene.riding)."""
    scene.reset()
    soil = scene.soil
    soil.reset(keep=3)
    d, m, r = scene.data, scene.model, soil.radius
    rear = m.geom('bucket_rear').id
    normal = d.geom_xmat[rear].reshape(3, 3)[:, 0]  # the rear plate's outward face (+x)
    outside = d.geom_xpos[rear] + normal * (m.geom_size[rear][0] + r - 0.003)
    far = np.array([2.0, -6.0, r + 0.002])
    for k, place in enumerate((outside, far, far + [0.0, 2.0 * r - 0.003, 0.0])):
        d.qpos[scene.particle_qadr[k]:scene.particle_qadr[k] + 3] = place
    mujoco.mj_forward(scene.model, d)
    none = np.zeros(len(scene.particle_bodies), dtype=bool)
    riding = scene.riding(none)
    assert riding[0] and not riding[1] and not riding[2]
    in_bucket = none.copy()
    in_bucket[1] = True  # as if particle 1 were in the cavity: particle 2 touches it
    riding = scene.riding(in_bucket)
    assert riding[0] and riding[2]
    soil.reset()
