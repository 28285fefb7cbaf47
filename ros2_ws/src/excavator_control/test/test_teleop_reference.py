"""Tests of the teleop core: rates integrated into the joint reference within limits (no ROS)."""
import math

from excavator_control.teleop_reference import command_problem, TeleopConfig, TeleopReference
import numpy as np
import pytest

Q0 = np.array([0.0, -0.6, 1.5, 2.2])
DT = 0.01


def drive(tele, mode, velocity, seconds, t0=0.0, measured=None, every=1):
    """Send `velocity` every `every` steps for `seconds`; the arm follows perfectly unless
    `measured` is given. Returns (times, q, qd, qdd, steps)."""
    out = []
    t = t0
    n = int(round(seconds / DT))
    for k in range(n):
        t = round(t0 + (k + 1) * DT, 9)
        if velocity is not None and k % every == 0:
            assert tele.command(mode, velocity, t) is None
        meas = tele.q if measured is None else measured
        out.append((t, tele.step(t, meas, DT)))
    times = np.array([o[0] for o in out])
    steps = [o[1] for o in out]
    return (times, np.array([s.q for s in steps]), np.array([s.qd for s in steps]),
            np.array([s.qdd for s in steps]), steps)


def started(kin, config=None, q=Q0):
    tele = TeleopReference(kin, config)
    tele.start(q, np.zeros(4), 0.0)
    return tele


def test_joint_mode_ramps_to_the_rate_within_the_acceleration_limit(kin):
    tele = started(kin)
    _, q, qd, qdd, _ = drive(tele, 'joint', [0.2, 0.0, 0.0, 0.0], 3.0)
    acc = np.asarray(tele.config.accel_limit)
    assert np.all(np.abs(qdd) <= acc + 1e-9)
    assert qd[-1, 0] == pytest.approx(0.2)
    assert np.all(qd[:, 1:] == 0.0) and np.all(q[:, 1:] == Q0[1:])
    # 0.2 rad/s reached after 0.2 / 0.3 s; the swing covered the ramp and the cruise.
    ramp = 0.2 / acc[0]
    assert q[-1, 0] == pytest.approx(0.2 * (3.0 - ramp) + 0.5 * 0.2 * ramp, abs=2e-3)


def test_joint_rates_are_clamped_to_the_speed_limits(kin):
    tele = started(kin)
    _, _, qd, _, _ = drive(tele, 'joint', [5.0, 0.0, 0.0, -5.0], 8.0)
    limit = tele.config.speed_fraction * kin.velocity_limit
    assert qd[-1, 0] == pytest.approx(limit[0])
    assert np.all(np.abs(qd) <= limit + 1e-12)


def test_the_deadman_brings_the_reference_to_rest_and_holds(kin):
    tele = started(kin)
    drive(tele, 'joint', [0.2, 0.0, 0.0, 0.0], 2.0)
    t_last = tele.command_time
    times, q, qd, _, steps = drive(tele, 'joint', None, 3.0, t0=2.0)
    expired = np.array([s.expired for s in steps])
    finished = np.array([s.finished for s in steps])
    # Nothing changes within the timeout; then it decelerates at the limit and holds.
    assert not np.any(expired[times - t_last <= tele.config.deadman_timeout - 1e-9])
    assert finished[-1] and np.all(qd[-1] == 0.0)
    first = int(np.argmax(finished))
    assert np.all(q[first:] == q[first])
    stop_time = 0.2 / tele.config.accel_limit[0]
    assert times[first] - t_last == pytest.approx(tele.config.deadman_timeout + stop_time,
                                                  abs=0.03)
    assert not tele.driving(times[-1])


def test_a_joint_stops_inside_its_limit_and_the_others_go_on(kin):
    tele = started(kin)
    # Boom down (positive) towards its upper limit, stick in at the same time.
    _, q, qd, _, steps = drive(tele, 'joint', [0.0, 0.6, 0.1, 0.0], 6.0)
    upper, margin = kin.upper[1], tele.config.limit_margin
    assert q[:, 1].max() <= upper - margin + 1e-12
    assert q[-1, 1] == pytest.approx(upper - margin, abs=2e-3) and qd[-1, 1] == 0.0
    assert qd[-1, 2] == pytest.approx(0.1)    # the stick goes on
    assert any(s.at_limit for s in steps)


def test_task_mode_moves_the_pivot_along_the_commanded_direction(kin):
    tele = started(kin)
    p0 = kin.fk(Q0)
    _, q, _, _, steps = drive(tele, 'task', [0.0, 0.0, 0.3, 0.0], 2.0)
    p1 = kin.fk(q[-1])
    assert p1[2] - p0[2] > 0.3
    assert np.linalg.norm(p1[:2] - p0[:2]) < 1e-3
    assert abs(p1[3] - p0[3]) < 1e-9      # q = boom + stick + bucket is kept exactly
    assert not any(s.at_limit for s in steps)


def test_task_mode_scales_too_fast_rates_down_keeping_the_direction(kin):
    tele = started(kin)
    p0 = kin.fk(Q0)
    direction = np.array([-0.6, 0.8, 0.0])
    _, q, qd, _, _ = drive(tele, 'task', np.append(20.0 * direction, 0.0), 1.0)
    limit = tele.config.speed_fraction * kin.velocity_limit
    assert np.all(np.abs(qd) <= limit + 1e-9)
    moved = kin.fk(q[-1])[:3] - p0[:3]
    assert np.linalg.norm(moved) > 0.05
    # Within a few degrees (the rates lag the changing J^-1 v by the acceleration limit);
    # clipping each joint on its own instead would turn the motion by tens of degrees.
    assert np.linalg.norm(np.cross(moved / np.linalg.norm(moved), direction)) < 0.1


def test_task_mode_stops_the_whole_motion_at_a_joint_limit(kin):
    tele = started(kin)
    # Pull the pivot in and down: the stick folds towards its upper limit.
    _, q, qd, _, steps = drive(tele, 'task', [-1.0, 0.0, -0.3, 0.0], 12.0)
    assert any(s.at_limit for s in steps)
    assert np.all(q <= kin.upper + 1e-12) and np.all(q[:, 1:] >= kin.lower[1:] - 1e-12)
    assert np.abs(qd[-1]).max() < 1e-6     # everything stopped, not only the joint at the limit


def test_the_reference_never_leads_a_stuck_arm_by_more_than_max_lead(kin):
    tele = started(kin)
    _, q, _, _, steps = drive(tele, 'joint', [0.5, 0.0, 0.0, 0.0], 4.0, measured=Q0)
    assert np.abs(q - Q0).max() <= tele.config.max_lead + 1e-12
    assert steps[-1].leash


def test_zero_dt_does_not_integrate(kin):
    tele = started(kin)
    tele.command('joint', [0.3, 0.0, 0.0, 0.0], 0.0)
    step = tele.step(0.0, Q0, 0.0)
    assert np.all(step.q == Q0) and np.all(step.qd == 0.0)


@pytest.mark.parametrize('mode, velocity, words', [
    ('twist', [0, 0, 0, 0], "'joint' or 'task'"),
    ('joint', [0, 0, 0], '4 values'),
    ('task', [0, math.nan, 0, 0], 'finite'),
    ('joint', [0, 0, math.inf, 0], 'finite'),
])
def test_bad_commands_are_refused_with_a_reason(kin, mode, velocity, words):
    assert words in command_problem(mode, velocity)
    tele = started(kin)
    assert words in tele.command(mode, velocity, 0.1)
    assert tele.command_time == -math.inf


@pytest.mark.parametrize('field, value', [
    ('deadman_timeout', 0.0), ('speed_fraction', 1.5), ('accel_limit', [1.0, 1.0, 1.0]),
    ('accel_limit', [1.0, 0.0, 1.0, 1.0]), ('max_lead', math.nan)])
def test_bad_configurations_are_refused(kin, field, value):
    config = TeleopConfig(**{field: value})
    assert field in config.problem()
    with pytest.raises(ValueError):
        TeleopReference(kin, config)


def test_driving_is_a_recent_non_zero_command_or_motion(kin):
    tele = started(kin)
    assert not tele.driving(0.0)
    tele.command('joint', [0.0, 0.0, 0.0, 0.0], 0.0)
    assert not tele.driving(0.05)
    tele.command('joint', [0.1, 0.0, 0.0, 0.0], 0.1)
    assert tele.driving(0.2)
    tele.stop()
    assert not tele.driving(0.2)
