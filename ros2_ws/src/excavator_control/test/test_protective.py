"""The protective field: the running plan's coming sweep against moving obstacles (no ROS)."""
import math

from excavator_control.protective import FieldConfig, Obstacle, poses_ahead, ProtectiveField
from excavator_control.protective import silence
import numpy as np
import pytest

Q0 = np.array([0.0, -0.6, 1.5, 2.2])


@pytest.fixture(scope='module')
def field():
    return ProtectiveField(FieldConfig(stop_time=1.0, reaction_time=0.3, margin=0.3))


def swing(t_end=4.0, rate=0.4, n=401):
    """A swing at rate [rad/s] from Q0: joints at times t."""
    t = np.linspace(0.0, t_end, n)
    Q = np.tile(Q0, (n, 1))
    Q[:, 0] = rate * t
    return t, Q


def sample_of(t, Q):
    return lambda s: np.array([np.interp(s, t, Q[:, j]) for j in range(4)])


def bucket_xy(field, q):
    sp = field.collision.spheres(q[None])[0]
    return sp[np.argmax(np.hypot(sp[:, 0], sp[:, 1]))][:2]


def test_a_pole_ahead_within_the_horizon_trips_and_one_beyond_does_not(field):
    t, Q = swing()
    sample = sample_of(t, Q)
    cfg = field.config
    poses, ahead = poses_ahead(sample, 0.0, cfg.horizon, cfg.step, t[-1])
    assert math.isclose(ahead[-1], cfg.horizon) and poses.shape == (len(ahead), 4)
    near = bucket_xy(field, sample(1.0))      # where the bucket is 1.0 s ahead
    trip = field.check(poses, ahead, [Obstacle('pole', *near, 0.3, 6.0)])
    assert trip is not None and trip.obstacle == 'pole' and trip.distance < cfg.margin
    assert 0.5 <= trip.after <= 1.3 and 'pole' in trip.sentence(cfg.margin)
    far = bucket_xy(field, sample(3.5))       # 3.5 s ahead: beyond the 1.3 s horizon
    assert field.check(poses, ahead, [Obstacle('pole', *far, 0.3, 6.0)]) is None
    # ... until the plan gets there.
    poses, ahead = poses_ahead(sample, 2.5, cfg.horizon, cfg.step, t[-1])
    assert field.check(poses, ahead, [Obstacle('pole', *far, 0.3, 6.0)]) is not None


def test_a_person_walking_into_the_sweep_trips_one_walking_away_does_not(field):
    t, Q = swing()
    sample = sample_of(t, Q)
    cfg = field.config
    poses, ahead = poses_ahead(sample, 0.0, cfg.horizon, cfg.step, t[-1])
    meet = bucket_xy(field, sample(1.0))
    out = meet / np.linalg.norm(meet)       # from the swing axis, out past the reach
    # 1.4 m/s in, towards the spot the bucket reaches in 1 s, from 1.4 m farther out.
    walking_in = Obstacle('person', *(meet + 1.4 * out), 0.3, 1.8, *(-1.4 * out))
    assert field.check(poses, ahead, [walking_in]) is not None
    # The same person 1.4 m out, walking away from the machine.
    away = Obstacle('person', *(meet + 1.4 * out), 0.3, 1.8, *(1.4 * out))
    assert field.check(poses, ahead, [away]) is None


def test_a_low_object_under_the_bucket_does_not_trip(field):
    t, Q = swing()
    sample = sample_of(t, Q)
    cfg = field.config
    poses, ahead = poses_ahead(sample, 0.0, cfg.horizon, cfg.step, t[-1])
    under = bucket_xy(field, sample(0.5))
    assert field.check(poses, ahead, [Obstacle('box', *under, 0.4, 0.5)]) is None


def test_bad_configs_are_refused():
    with pytest.raises(ValueError, match='step'):
        FieldConfig(step=0.0)
    with pytest.raises(ValueError, match='margin'):
        FieldConfig(margin=-1.0)
    with pytest.raises(ValueError, match='pieces'):
        FieldConfig(pieces=0)
    with pytest.raises(ValueError, match='joints_ahead'):
        ProtectiveField().check(np.zeros((3, 4)), np.zeros(2), [])


def test_a_person_walking_under_the_bucket_trips_a_box_standing_there_does_not(field):
    """Nothing moving may pass under the suspended bucket; a still low object may (the plan
    lifts over it)."""
    t, Q = swing()
    sample = sample_of(t, Q)
    cfg = field.config
    poses, ahead = poses_ahead(sample, 0.0, cfg.horizon, cfg.step, t[-1])
    under = bucket_xy(field, sample(0.6))
    assert field.check(poses, ahead, [Obstacle('box', *under, 0.3, 0.3)]) is None
    walking = Obstacle('person', *under, 0.3, 0.3, 0.0, 1.0)
    assert field.check(poses, ahead, [walking]) is not None


def test_a_silent_perception_is_a_stop_once_it_was_heard():
    """No perception/obstacles for more than stale_time while a plan runs: the field is blind
    (perception was killed mid-swing, and the plan ran on unchecked for 6 s)."""
    limit = FieldConfig().stale_time
    assert silence(None, 10.0, 30.0, limit) is None             # never heard: no field armed
    assert silence(10.0, 9.0, 10.0 + limit, limit) is None      # within the limit
    why = silence(10.0, 9.0, 10.0 + limit + 0.1, limit)
    assert why.startswith('protective stop: no perception/obstacles for 0.60 s') and \
        'is perception running?' in why
    # Counted from the plan's start when that is later (a plan that begins now is not stale).
    assert silence(10.0, 20.0, 20.0 + limit, limit) is None
    assert silence(10.0, 20.0, 20.0 + limit + 0.01, limit) is not None
    with pytest.raises(ValueError, match='stale_time'):
        FieldConfig(stale_time=-1.0)
