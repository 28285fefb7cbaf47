"""Tests of the joint PID core: P, I, D, feed-forward, effort limits, anti-windup (no ROS)."""
import math

from excavator_control.pid import FeedForward, gain_problem, gains_problem, JointController
from excavator_control.pid import JointPid, PidGains
import numpy as np
import pytest

LIMIT = np.array([80e3, 550e3, 250e3, 90e3])
Q0 = np.array([0.0, -0.6, 1.5, 2.2])


def gains(kp=(1e6,) * 4, ki=(0.0,) * 4, kd=(1e5,) * 4, i_limit=(1e5,) * 4):
    return PidGains.from_lists(kp, ki, kd, i_limit)


def test_p_d_and_feed_forward_add_up_below_the_limits():
    pid = JointPid(gains(), LIMIT)
    e = np.array([0.01, -0.02, 0.03, 0.0])
    ed = np.array([0.1, 0.0, -0.1, 0.2])
    ff = np.array([1e3, -2e3, 0.0, 5e3])
    out = pid.update(e, ed, ff, 0.01)
    assert out.tau == pytest.approx(ff + 1e6 * e + 1e5 * ed)
    assert out.proportional == pytest.approx(1e6 * e)
    assert out.derivative == pytest.approx(1e5 * ed)
    assert not out.saturated.any()


def test_output_is_clipped_to_the_effort_limits():
    pid = JointPid(gains(kp=(1e8,) * 4), LIMIT)
    out = pid.update([1.0, -1.0, 1.0, -1.0], np.zeros(4), np.zeros(4), 0.01)
    assert out.tau == pytest.approx([LIMIT[0], -LIMIT[1], LIMIT[2], -LIMIT[3]])
    assert out.saturated.all()
    # The feed-forward alone is limited too.
    out = pid.update(np.zeros(4), np.zeros(4), 10 * LIMIT, 0.01)
    assert out.tau == pytest.approx(LIMIT)


def test_integrator_accumulates_ki_e_dt_and_is_bounded_by_i_limit():
    pid = JointPid(gains(kp=(0.0,) * 4, ki=(1e5,) * 4, kd=(0.0,) * 4, i_limit=(3e4,) * 4),
                   LIMIT)
    e = np.array([0.1, 0.0, -0.1, 0.05])
    for _ in range(10):
        out = pid.update(e, np.zeros(4), np.zeros(4), 0.1)
    assert out.integral == pytest.approx(1e5 * e * 1.0)
    assert out.tau == pytest.approx(out.integral)
    for _ in range(100):
        out = pid.update(e, np.zeros(4), np.zeros(4), 0.1)
    assert out.integral == pytest.approx([3e4, 0.0, -3e4, 3e4])


def test_no_integration_without_a_valid_time_step():
    pid = JointPid(gains(ki=(1e5,) * 4), LIMIT)
    for dt in (0.0, -0.01, math.nan, math.inf):
        out = pid.update(np.full(4, 0.1), np.zeros(4), np.zeros(4), dt)
        assert not out.integral.any(), dt


def test_anti_windup_keeps_the_integrator_from_growing_while_saturated():
    """A long saturation must not wind the integrator up: the output leaves the limit at once."""
    g = gains(kp=(1e6,) * 4, ki=(1e6,) * 4, kd=(0.0,) * 4, i_limit=(1e9,) * 4)
    pid = JointPid(g, LIMIT)
    big = np.full(4, 1.0)  # kp e alone is far past every limit
    for _ in range(500):
        out = pid.update(big, np.zeros(4), np.zeros(4), 0.01)
    assert out.saturated.all()
    assert np.all(np.abs(out.integral) < 1e-9), 'the integrator wound up while saturated'
    # The error reverses to a small negative value: a wound-up integrator (5e6 N*m here) would
    # keep the output at the positive limit; with anti-windup it goes negative right away.
    out = pid.update(np.full(4, -0.01), np.zeros(4), np.zeros(4), 0.01)
    assert np.all(out.tau < 0.0)
    assert not out.saturated.any()


def test_anti_windup_still_lets_the_integrator_pull_back_from_saturation():
    g = gains(kp=(0.0,) * 4, ki=(1e6,) * 4, kd=(0.0,) * 4, i_limit=(1e9,) * 4)
    pid = JointPid(g, LIMIT)
    pid.i_term[:] = 0.5 * LIMIT
    # The feed-forward saturates the output; a negative error unwinds the integrator.
    out = pid.update(np.full(4, -0.01), np.zeros(4), 2 * LIMIT, 0.01)
    assert out.integral == pytest.approx(0.5 * LIMIT - 1e6 * 0.01 * 0.01)
    # A positive error would push further into saturation: refused.
    before = pid.i_term.copy()
    pid.update(np.full(4, 0.01), np.zeros(4), 2 * LIMIT, 0.01)
    assert pid.i_term == pytest.approx(before)


def test_gain_change_while_running_is_bumpless():
    pid = JointPid(gains(ki=(1e6,) * 4, i_limit=(1e6,) * 4), LIMIT)
    for _ in range(5):
        pid.update(np.full(4, 0.01), np.zeros(4), np.zeros(4), 0.01)
    before = pid.update(np.full(4, 0.01), np.zeros(4), np.zeros(4), 0.0).tau
    pid.set_gains(gains(ki=(5e6,) * 4, i_limit=(1e6,) * 4))
    after = pid.update(np.full(4, 0.01), np.zeros(4), np.zeros(4), 0.0).tau
    assert after == pytest.approx(before)
    # A smaller i_limit clamps the stored integrator at once.
    pid.set_gains(gains(ki=(5e6,) * 4, i_limit=(10.0,) * 4))
    assert np.all(np.abs(pid.i_term) <= 10.0)


@pytest.mark.parametrize('value, words', [
    ([1.0, 2.0, -3.0, 4.0], 'negative'),
    ([1.0, math.nan, 3.0, 4.0], 'finite'),
    ([1.0, 2.0, math.inf, 4.0], 'finite'),
    ([1.0, 2.0, 3.0], '4 values'),
    ('abc', '4'),
])
def test_bad_gains_are_refused_with_a_reason(value, words):
    why = gain_problem('kp', value)
    assert why is not None and words in why
    assert 'kp' in why
    with pytest.raises(ValueError, match='kp'):
        PidGains.from_lists(value, [0.0] * 4, [0.0] * 4, [0.0] * 4)


def test_good_gains_pass():
    assert gains_problem(kp=[0.0, 1.0, 2.0, 3.0], ki=[0.0] * 4) is None


def test_non_finite_inputs_never_reach_the_output():
    pid = JointPid(gains(), LIMIT)
    with pytest.raises(ValueError, match='finite'):
        pid.update([math.nan, 0.0, 0.0, 0.0], np.zeros(4), np.zeros(4), 0.01)
    with pytest.raises(ValueError, match='finite'):
        pid.update(np.zeros(4), np.zeros(4), [0.0, math.inf, 0.0, 0.0], 0.01)


def test_feed_forward_is_rnea_with_payload_and_damping(kin):
    ff = FeedForward(kin, payload_kg=1600.0)
    assert ff.torque(Q0, np.zeros(4), np.zeros(4)) == pytest.approx(
        kin.gravity_torques(Q0, payload_kg=1600.0))
    qd = np.array([0.3, -0.2, 0.1, 0.5])
    qdd = np.array([0.2, 0.1, -0.3, 1.0])
    assert ff.torque(Q0, qd, qdd) == pytest.approx(
        kin.inverse_dynamics(Q0, qd, qdd, payload_kg=1600.0, include_damping=True))
    # The payload is held up by the boom: it needs more torque than the empty bucket.
    empty = FeedForward(kin).gravity(Q0)
    assert abs(ff.gravity(Q0)[1]) > abs(empty[1]) + 5e4
    with pytest.raises(ValueError, match='payload_kg'):
        ff.set_payload(-1.0)


def test_controller_feed_forward_uses_the_reference_and_clips(kin):
    ctl = JointController(kin, gains(kp=(0.0,) * 4, kd=(0.0,) * 4), payload_kg=0.0)
    qdd = np.array([0.0, 0.5, 0.0, 0.0])
    out = ctl.command(Q0, np.zeros(4), qdd, Q0 + 0.1, np.ones(4), 0.01)
    assert out.tau == pytest.approx(kin.clip_effort(
        kin.inverse_dynamics(Q0, np.zeros(4), qdd, include_damping=True)))
    huge = ctl.command(Q0, np.zeros(4), np.full(4, 1e3), Q0, np.zeros(4), 0.01)
    assert np.all(np.abs(huge.tau) <= kin.effort_limit)


def test_a_plans_extra_feed_forward_adds_to_the_models(kin):
    ctl = JointController(kin, gains(kp=(0.0,) * 4, kd=(0.0,) * 4), payload_kg=0.0)
    zero = np.zeros(4)
    extra = np.array([1e4, -2e4, 3e4, -4e3])
    plain = ctl.command(Q0, zero, zero, Q0, zero, 0.01)
    pushed = ctl.command(Q0, zero, zero, Q0, zero, 0.01, extra)
    assert pushed.tau == pytest.approx(kin.clip_effort(plain.feed_forward + extra))


def _hold(kin, ki_scale: float, seconds: float = 6.0) -> np.ndarray:
    """Hold Q0 on the model's own dynamics with a 1.6 t payload the feed-forward ignores.

    The plant integrates qdd = M^-1 (tau - h) with M and h from the kinematics core's RNEA
    (payload included, MJCF damping included); the controller runs every 10 ms.
    """
    ctl = JointController(kin, PidGains.from_lists(
        [4e6, 1.2e7, 6e6, 8e5], [ki_scale * v for v in (8e6, 4.8e7, 2.4e7, 3.2e6)],
        [1.5e6, 2.5e6, 6e5, 5e4], [4e4, 3e5, 1e5, 4e4]), payload_kg=0.0)
    q, qd = Q0.copy(), np.zeros(4)
    h, ctl_every = 0.002, 5
    tau = np.zeros(4)
    zero = np.zeros(4)
    for k in range(int(seconds / h)):
        if k % ctl_every == 0:
            tau = ctl.command(Q0, zero, zero, q, qd, h * ctl_every).tau
        bias = kin.inverse_dynamics(q, qd, zero, payload_kg=1600.0, include_damping=True)
        grav = kin.gravity_torques(q, payload_kg=1600.0)
        mass = np.column_stack([kin.inverse_dynamics(q, zero, e, payload_kg=1600.0) - grav
                                for e in np.eye(4)])
        qd = qd + h * np.linalg.solve(mass, tau - bias)
        q = q + h * qd
    return q - Q0


def test_integral_removes_the_error_of_an_unmodelled_payload(kin):
    """Closed loop on the model's own dynamics: P+D leaves a sag, the integrator removes it."""
    sag = _hold(kin, ki_scale=0.0)
    held = _hold(kin, ki_scale=1.0)
    assert np.abs(sag[1:]).max() > 3e-3, sag
    assert np.abs(held[1:]).max() < 0.1 * np.abs(sag[1:]).max(), (sag, held)
