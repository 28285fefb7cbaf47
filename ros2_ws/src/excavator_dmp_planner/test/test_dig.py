"""Fitting a dig's depth to a fill (no ROS): the predicted cut, the bisection, the scaling, the
cut's depth and efforts (a cut too deep stalls), the dig planned turned with its entry."""
import math
from pathlib import Path

from excavator_description.kinematics import ExcavatorKinematics
from excavator_dmp_planner.dig import (bucket_rotation, cut_efforts, field_from_map, fit_depth,
                                       lowest_points,
                                       PileMapState, predict_fill, scaled_weights, SoilFigures,
                                       surface_at, sweep_cut, turn_xy, turned_goal, TurnedDMP)
from excavator_dmp_planner.dmp import DMP
import numpy as np
import pytest


def _layer(height: float = 1.0) -> PileMapState:
    """A flat layer of soil `height` m thick over x 5..11, y -3..3 m (0.2 m cells)."""
    xs, ys = 5.0 + 0.2 * np.arange(31), -3.0 + 0.2 * np.arange(31)
    return PileMapState(0.0, xs[0], ys[0], 0.2, np.full((len(ys), len(xs)), height))


def _drag(depth: float, n: int = 60, x_from: float = 9.5, x_to: float = 7.0) -> np.ndarray:
    """Pivot poses of a drag towards the machine along x at y 0, the bucket's mouth facing the
    machine (q = 1.6 rad: the chord pointing down), its lowest point `depth` m into the layer."""
    x = np.linspace(x_from, x_to, n)
    q = np.full(n, 1.6)
    # The box's lowest corner is the tip (1.5 m along the chord, pointing down).
    z = 1.0 - depth + 1.57 * np.sin(q)
    return np.column_stack([x, np.zeros(n), z, q])


def test_the_bucket_frame_turns_with_the_swing_and_pitches_down():
    r = bucket_rotation(0.0, 5.0, 0.0)    # swung 90 deg: x along +y
    np.testing.assert_allclose(r[:, 0], [0.0, 1.0, 0.0], atol=1e-12)
    r = bucket_rotation(5.0, 0.0, math.pi / 2)   # pitched 90 deg: x pointing down
    np.testing.assert_allclose(r[:, 0], [0.0, 0.0, -1.0], atol=1e-12)


def test_a_deeper_drag_is_predicted_to_take_more_up_to_the_capacity():
    takes = [predict_fill(_drag(d), field_from_map(_layer(), 1600.0), 1840.0)
             for d in (0.05, 0.15, 0.3, 1.0)]
    assert takes[0] < takes[1] < takes[2] <= 1840.0
    assert takes[3] == pytest.approx(1840.0)
    # A drag above the layer takes nothing.
    assert predict_fill(_drag(-0.2), field_from_map(_layer(), 1600.0), 1840.0) == 0.0


def test_unseen_cells_are_filled_in_from_their_neighbours():
    pile = _layer()
    pile.heights[:, 10:20] = np.nan
    field = field_from_map(pile, 1600.0)
    assert field.surface(8.0, 0.0) == pytest.approx(1.0)
    assert surface_at(pile, 8.0, 0.0) == (0.0, False)
    assert surface_at(pile, 5.0, 0.0) == (pytest.approx(1.0), True)


def test_the_bisection_finds_the_scale_that_fills_as_asked():
    def predict(k):   # a fill growing with the depth scale, saturating at the capacity
        return min(1840.0, 900.0 * k)
    fit = fit_depth(predict, 1600.0)
    assert abs(predict(fit.scale) - 1600.0) <= 40.0 and fit.tries <= 14
    assert fit_depth(predict, 100.0).scale == pytest.approx(0.2)    # below the range: the end
    assert fit_depth(predict, 1900.0).scale == pytest.approx(2.5)


def test_scaling_one_dimension_of_the_weights_leaves_the_others():
    w = np.arange(12.0).reshape(4, 3)
    out = scaled_weights(w, 2, 0.5)
    np.testing.assert_allclose(out[2], w[2] * 0.5)
    np.testing.assert_allclose(np.delete(out, 2, axis=0), np.delete(w, 2, axis=0))
    assert out is not w and w[2, 0] == 6.0


# --- the cut's depth and efforts, the turned frame, the planner's fit (stall) -------------------
ROOT = Path(__file__).resolve().parents[4]


@pytest.fixture(scope='module')
def kin():
    return ExcavatorKinematics()


def test_the_sweep_reads_the_drags_depth():
    for depth in (0.2, 0.5):
        sweep = sweep_cut(_drag(depth), field_from_map(_layer(), 1600.0), 1840.0)
        cutting = sweep.depth[5:-5]
        assert np.median(cutting) == pytest.approx(depth, abs=0.05), np.median(cutting)
        assert np.all(np.diff(sweep.load) >= 0.0) and sweep.load[-1] == sweep.taken


def _drag_efforts(kin, depth):
    """(joints, efforts, the gravity's share of them) along a drag from 8 to 6.5 m."""
    pos = _drag(depth, x_from=8.0, x_to=6.5)
    ik = kin.ik_trajectory(pos, None, kin.nominal)
    assert ik.success, ik.reason
    sweep = sweep_cut(pos, field_from_map(_layer(), 1600.0), 1840.0)

    def gravity(Q, payload):
        zero = np.zeros_like(Q)
        return kin.inverse_dynamics_batch(Q, zero, zero, payload)
    tau = cut_efforts(sweep, ik.q, SoilFigures(), kin.fk_batch, gravity)
    return ik.q, tau, gravity(ik.q, sweep.taken)


def test_the_efforts_push_the_edge_through_the_soil_and_a_deep_cut_needs_more_than_the_machine(
        kin):
    q, tau, held = _drag_efforts(kin, 0.2)
    # The actuators do positive work against the soil along the drag's motion.
    qd = np.gradient(q, axis=0)
    assert float(np.sum((tau - held) * qd)) > 0.0
    # From the 5th pose on (the drag starts buried in the layer's side: deeper there).
    shallow = (np.abs(tau[5:]) / kin.effort_limit).max()
    _, deep_tau, _ = _drag_efforts(kin, 1.0)
    deep = (np.abs(deep_tau[5:]) / kin.effort_limit).max()
    # 0.2 m: 5.6 kN at the edge; 1.0 m: 141 kN (the earthmoving equation, N_gamma 8), more than
    # the stick's 250 kN m or the bucket's 90 kN m can push at the edge.
    assert shallow < 0.9 < deep, (shallow, deep)


def test_a_tip_that_barely_moves_meets_little_of_the_soil_whichever_way_it_creeps(kin):
    """The drag pauses buried and creeps on, half sideways, at 5 mm/s (where a dig's drag turns
    into its lift): by direction alone the edge would meet the whole resistance sideways and
    the swing could not hold it; with the poses' time step the sweep knows the tip barely
    moves, and the resistance ramps down with its speed, as in the simulator
    (soil.resistance_speed)."""
    drag = _drag(0.5, x_from=8.0, x_to=7.0, n=25)
    creep = np.repeat(drag[-1:], 20, axis=0)
    step = 0.0002 / math.sqrt(2.0) * np.arange(1, 21)   # 0.2 mm a step of 40 ms
    creep[:, 0] -= step
    creep[:, 1] += step
    pos = np.concatenate([drag, creep])
    ik = kin.ik_trajectory(pos, None, kin.nominal)
    assert ik.success, ik.reason

    def gravity(Q, payload):
        zero = np.zeros_like(Q)
        return kin.inverse_dynamics_batch(Q, zero, zero, payload)

    def swing_share(dt):
        sweep = sweep_cut(pos, field_from_map(_layer(), 1600.0), 1840.0, dt=dt)
        tau = cut_efforts(sweep, ik.q, SoilFigures(), kin.fk_batch, gravity)
        return np.abs(tau[25:, 0]).max() / kin.effort_limit[0], sweep

    by_direction, _ = swing_share(None)
    ramped, sweep = swing_share(0.04)
    np.testing.assert_allclose(sweep.speed[26:], 0.005, rtol=0.03)   # the tip, not the pivot
    assert sweep.depth[26:].min() > 0.3      # still buried: the same cut, crept through slowly
    assert by_direction > 1.0 > 0.5 > ramped, (by_direction, ramped)


def _line_dmp():
    """A DMP of a bent line in x, y, z, q (no bag)."""
    t = np.linspace(0.0, 2.0, 201)
    s = t / 2.0
    pos = np.column_stack([8.0 - 1.0 * s, -1.0 + 0.3 * np.sin(np.pi * s), 2.5 - 0.5 * s,
                           1.2 + 1.0 * s])
    return DMP.fit([(t, pos)])


def test_a_turned_dmp_plans_the_same_shape_turned_about_the_swing_axis():
    dmp = _line_dmp()
    a = math.radians(25.0)
    base = dmp.plan(dmp.x0, dmp.g, tau=dmp.tau, dt=0.01)
    turned = TurnedDMP(dmp, a).plan(turn_xy(dmp.x0, a), turn_xy(dmp.g, a), tau=dmp.tau, dt=0.01)
    np.testing.assert_allclose(turned.pos, turn_xy(base.pos, a), atol=1e-9)
    np.testing.assert_allclose(turned.vel, turn_xy(base.vel, a), atol=1e-9)
    np.testing.assert_allclose(turned_goal(dmp, turn_xy(dmp.x0, a)), turn_xy(dmp.g, a),
                               atol=1e-12)
    # A start elsewhere on the turned ray (1.5 m in, 0.4 m up): the same path, moved rigidly.
    r0 = math.hypot(dmp.x0[0], dmp.x0[1])
    shift = turn_xy(np.array([dmp.x0[0] * (r0 - 1.5) / r0 - dmp.x0[0],
                              dmp.x0[1] * (r0 - 1.5) / r0 - dmp.x0[1], 0.4, 0.0]), a)
    start = turn_xy(dmp.x0, a) + shift
    moved = TurnedDMP(dmp, a).plan(start, turned_goal(dmp, start), tau=dmp.tau, dt=0.01)
    np.testing.assert_allclose(moved.pos, turn_xy(base.pos, a) + shift, atol=1e-9)


@pytest.fixture(scope='module')
def planner(tmp_path_factory):
    from excavator_dmp_planner.planner import Planner
    p = Planner(str(tmp_path_factory.mktemp('library')))
    assert p.learn(str(ROOT / 'bags' / 'demo_dig'), 'dig').success
    return p


def _pile_map(height=1.0):
    xs, ys = 5.0 + 0.2 * np.arange(31), -4.0 + 0.2 * np.arange(41)
    return PileMapState(0.0, xs[0], ys[0], 0.2, np.full((len(ys), len(xs)), height))


def test_a_dig_off_the_demonstrations_bearing_cuts_along_its_ray_and_ends_turned(planner):
    dmp = dict(zip(planner.names(), planner.entries()))['dig']
    entry = np.array([7.3, 0.8, 2.3, 1.2])           # 6 deg left; the demonstration's: -9 deg
    res = planner.plan('dig', start=entry, timing='optimal', fill_kg=1000.0, pile=_pile_map(),
                       payload_kg=0.0)
    assert res.success, res.message
    np.testing.assert_allclose(res.goal, turned_goal(dmp, entry), atol=1e-9)
    pos = res.plan.pos
    # While the edge is in the layer (1 m high), the pivot stays on the entry's ray.
    low = pos[:, 2] - 1.5 * np.sin(pos[:, 3]) < 1.0
    phi = math.atan2(entry[1], entry[0])
    off_ray = np.abs(-math.sin(phi) * pos[low, 0] + math.cos(phi) * pos[low, 1])
    assert low.any() and off_ray.max() < 0.15, off_ray.max()


def test_a_fill_that_needs_a_cut_too_deep_is_cut_to_what_the_efforts_allow(planner):
    """On a 1 m layer a heaped bucket needs a cut so deep that lifting out of it swings the
    bucket through the soil: the fit stops at the deepest cut within the efforts."""
    entry = np.array([7.3, 0.8, 1.5 + 1.5 * math.sin(1.2), 1.2])   # the tip 0.5 m above
    res = planner.plan('dig', start=entry, timing='optimal', fill_kg=1840.0, pile=_pile_map(),
                       payload_kg=0.0)
    assert res.success and 'would stall' in res.message, res.message
    shallow = planner.plan('dig', start=entry, timing='optimal', fill_kg=600.0,
                           pile=_pile_map(), payload_kg=0.0)
    assert shallow.success and 'stall' not in shallow.message, shallow.message
    assert shallow.depth_scale < res.depth_scale < 2.5
    assert 600.0 < res.predicted_fill_kg <= 1840.0


def test_a_fitted_dig_carries_its_soil_efforts_for_the_feed_forward(planner):
    """The plan's predicted soil efforts, one row per point: none at rest (the first and the
    last point) and, where the bucket cuts, efforts that push it through the soil."""
    entry = np.array([7.3, 0.8, 2.3, 1.2])
    res = planner.plan('dig', start=entry, timing='optimal', fill_kg=1000.0, pile=_pile_map(),
                       payload_kg=0.0)
    assert res.success, res.message
    tau = res.efforts
    assert tau is not None and tau.shape == (len(res.plan.t), 4)
    pos = res.plan.pos
    assert np.all(tau[0] == 0.0) and np.all(tau[-1] == 0.0)
    cutting = np.abs(tau).max(axis=1) > 0.0
    assert cutting.sum() > 20
    ik = planner.kin.ik_trajectory(pos, None, planner.kin.nominal)
    qd = np.gradient(ik.q, res.plan.t, axis=0)
    # The efforts do positive work along the motion through the soil (they push it through).
    assert float(np.sum(tau[cutting] * qd[cutting])) > 0.0
    plain = planner.plan('dig', start=entry, timing='optimal', fill_kg=0.0, pile=_pile_map(),
                         payload_kg=0.0)
    assert plain.success and plain.efforts is None   # the demonstration's depth: no prediction


def test_the_buckets_lowest_point_is_a_corner_of_its_plates():
    # Chord pointing down (q = pi/2): the tip, 1.57 m below the pivot; level (q = 0): the pivot's
    # height (the mouth faces down); curled (q = pi): the shell, 0.88 m below.
    pos = np.array([[7.0, 0.0, 2.0, math.pi / 2], [7.0, 1.0, 2.0, 0.0], [7.0, 0.0, 2.0, math.pi]])
    np.testing.assert_allclose(lowest_points(pos), [2.0 - 1.57, 2.0, 2.0 - 0.88], atol=1e-9)
    # The same as the box's corners turned by bucket_rotation.
    corners = np.array([[x, y, z] for x in (0.02, 1.57) for y in (-0.6, 0.6) for z in (0.0, 0.88)])
    for p in np.array([[6.0, 2.0, 1.5, 1.1], [5.0, -3.0, 1.0, 2.4]]):
        low = (p[:3] + corners @ bucket_rotation(p[0], p[1], p[3]).T)[:, 2].min()
        assert lowest_points(p[None])[0] == pytest.approx(low, abs=1e-12)


def test_a_dig_is_fitted_no_deeper_than_the_ground(planner):
    """On a thin layer a heaped bucket asks for a cut through the ground, which is rigid (a
    bucket planned into it stalls there): the fit stops with the bucket above it."""
    entry = np.array([7.3, 0.8, 1.5 + 1.5 * math.sin(1.2), 1.2])
    res = planner.plan('dig', start=entry, timing='optimal', fill_kg=1840.0,
                       pile=_pile_map(0.3), payload_kg=0.0)
    assert res.success and 'into the ground' in res.message, res.message
    low = lowest_points(res.plan.pos).min()
    assert planner.config.dig_ground_clearance - 0.02 <= low, low


def test_a_dig_from_far_out_ends_brought_in_within_reach(planner):
    """From an entry 8.4 m out, the demonstration's end moved with it (7.9 m out, the bucket
    curled at 3.08 rad) is past the bucket joint's limit: the goal comes in along its ray; a
    deep cut that would leave the reach is not fitted."""
    dmp = dict(zip(planner.names(), planner.entries()))['dig']
    entry = np.array([8.4, 0.3, 0.4 + 0.5 + 1.5 * math.sin(1.2), 1.2])
    rigid = turned_goal(dmp, entry)
    assert not planner.kin.ik(rigid, planner.kin.nominal).success
    res = planner.plan('dig', start=entry, timing='optimal', fill_kg=1840.0,
                       pile=_pile_map(0.4), payload_kg=0.0)
    assert res.success, res.message
    assert math.hypot(*res.goal[:2]) < math.hypot(*rigid[:2]) - 0.05
    assert math.atan2(res.goal[1], res.goal[0]) == pytest.approx(math.atan2(rigid[1], rigid[0]))
    assert res.depth_scale < 2.5 and 'leave the reach' in res.message
    # Its end is not on a joint limit (the load starts there; an end on the bucket's limit,
    # overshot by the tracking, left the load's start out of reach in an evaluation).
    end = planner.kin.ik(res.goal, planner.kin.nominal)
    assert end.success
    inside = planner.kin.upper - end.q, end.q - planner.kin.lower
    assert np.all(inside[0] >= 0.049) and np.all(inside[1] >= 0.049), inside
