"""On-board weighing (no ROS): the bucket's load from the efforts of a swing that carries it,
against the efforts the model itself makes for a known load."""
import math

from excavator_control.weighing import PayloadWeigher
from excavator_description.kinematics import ExcavatorKinematics, PAYLOAD_POINT
import numpy as np
import pytest


@pytest.fixture(scope='module')
def kin():
    return ExcavatorKinematics()


def _swing(kin, mass, point, duration=3.0, rate=100.0):
    """A load swing: the turret through 80 deg, the boom up and the stick in, smooth
    (cosine) profiles; the efforts RNEA makes with `mass` [kg] at `point` (bucket frame)."""
    t = np.arange(0.0, duration, 1.0 / rate)
    start = np.array([-0.3, -0.2, 1.6, 1.0])
    move = np.array([math.radians(80.0), 0.35, -0.3, 0.4])
    w = math.pi / duration
    s = 0.5 * (1.0 - np.cos(w * t))
    sd = 0.5 * w * np.sin(w * t)
    sdd = 0.5 * w * w * np.cos(w * t)
    q = start + s[:, None] * move
    qd = sd[:, None] * move
    qdd = sdd[:, None] * move
    tau = kin.inverse_dynamics_batch(q, qd, qdd, mass, include_damping=True,
                                     payload_point=point)
    return t, q, qd, tau


def _weigh(kin, samples, **kwargs):
    w = PayloadWeigher(kin, **kwargs)
    for row in zip(*samples):
        w.add(*row)
    return w.estimate()


@pytest.mark.parametrize('mass', [600.0, 1500.0, 2200.0])
def test_a_heaped_load_is_weighed_with_where_its_centre_is(kin, mass):
    """Heaped soil: its centre 0.35 m further out and 0.3 m higher than the cavity's."""
    point = np.add(PAYLOAD_POINT, (0.35, 0.0, 0.3))
    w = _weigh(kin, _swing(kin, mass, point))
    assert w is not None and w.fit == 'mass and centre'
    assert w.mass_kg == pytest.approx(mass, rel=0.01)
    assert w.offset == pytest.approx((0.35, 0.3), abs=0.05)
    # Read as a point at the cavity's centre (the centre's fit refused), the same load is
    # weighed some per cent off (its lever taken for its mass): why the centre is fit.
    only = _weigh(kin, _swing(kin, mass, point), max_offset=1e-9)
    assert only.fit == 'mass only'
    assert abs(only.mass_kg / mass - 1.0) > 0.02


def test_an_empty_bucket_weighs_nothing(kin):
    w = _weigh(kin, _swing(kin, 0.0, None))
    assert w is not None
    assert abs(w.mass_kg) < 5.0


def test_too_little_motion_is_no_weighing(kin):
    t, q, qd, tau = _swing(kin, 1500.0, None, duration=3.0)
    still = (t, q[:1].repeat(len(t), 0), np.zeros_like(qd), tau[:1].repeat(len(t), 0))
    assert _weigh(kin, still) is None          # the arm at rest: the brakes may hold it
    short = tuple(v[:40] for v in _swing(kin, 1500.0, None, duration=3.0))
    assert _weigh(kin, short, min_span=1.0) is None


def test_samples_out_of_order_or_not_finite_are_left_out(kin):
    t, q, qd, tau = _swing(kin, 1200.0, None)
    w = PayloadWeigher(kin)
    for i in range(len(t)):
        w.add(t[i], q[i], qd[i], tau[i])
        if i % 10 == 0:
            w.add(t[i] - 0.5, q[i], qd[i], tau[i] * 3.0)            # late
            w.add(t[i] + 0.001, q[i], qd[i], [math.nan] * 4)       # broken
    assert w.samples == len(t)
    assert w.estimate().mass_kg == pytest.approx(1200.0, rel=0.01)
    w.reset()
    assert w.samples == 0 and w.estimate() is None


def test_bad_settings_are_refused(kin):
    with pytest.raises(ValueError, match='min_span'):
        PayloadWeigher(kin, min_span=0.0)
    with pytest.raises(ValueError, match='stride'):
        PayloadWeigher(kin, stride=0)
