"""Tests of demonstration preprocessing (plain pytest, no ROS)."""

from excavator_dmp_planner.demo import (
    loading_motion, loading_motion_derivatives, preprocess, savgol_derivatives,
    synthetic_loading_demo)
import numpy as np
import pytest

IDLE_BEFORE, MOTION, IDLE_AFTER = 1.0, 4.0, 1.5


def noisy_recording(seed=0):
    """2 mm noise, +-3 ms timing jitter, idle 1 s before and 1.5 s after the motion."""
    return synthetic_loading_demo(duration=MOTION, noise_std=0.002, jitter_s=0.003,
                                  idle_before=IDLE_BEFORE, idle_after=IDLE_AFTER, seed=seed)


@pytest.fixture(scope='module', params=[0, 1, 2])
def noisy(request):
    t, y = noisy_recording(request.param)
    return t, y, preprocess(t, y)


def test_resampled_uniformly_from_zero(noisy):
    t, _, demo = noisy
    steps = np.diff(demo.t)
    assert demo.t[0] == 0.0
    np.testing.assert_allclose(steps, steps[0], rtol=0, atol=1e-12)
    assert steps[0] == pytest.approx(0.01, rel=1e-3)
    assert demo.pos.shape == demo.vel.shape == demo.acc.shape == (demo.t.shape[0], 4)
    assert t.min() <= demo.t_start <= t.max()


def test_idle_time_is_trimmed_around_the_motion(noisy):
    _, _, demo = noisy
    start, end = demo.t_start, demo.t_start + demo.duration
    # Bound: within 0.15 s of the true motion start and end.
    assert abs(start - IDLE_BEFORE) <= 0.15, start
    assert abs(end - (IDLE_BEFORE + MOTION)) <= 0.15, end
    # The idle time (2.5 s of the 6.5 s) is gone.
    assert demo.duration <= MOTION + 0.3


def test_position_velocity_acceleration_match_analytic(noisy):
    _, _, demo = noisy
    motion_t = demo.t + demo.t_start - IDLE_BEFORE
    pos = loading_motion(motion_t)
    vel, acc = loading_motion_derivatives(motion_t)
    rms = lambda e: np.sqrt(np.mean(e ** 2, axis=0))  # noqa: E731
    # Bounds for 2 mm noise at 100 Hz (peak speed 3 m/s, peak acceleration 2.8 m/s^2).
    assert np.all(rms(demo.pos - pos) <= 1.5e-3)
    assert np.all(rms(demo.vel - vel) <= 0.02)
    assert np.all(np.abs(demo.vel - vel) <= 0.08)
    assert np.all(rms(demo.acc - acc) <= 0.2)
    assert np.all(np.abs(demo.acc - acc) <= 0.8)


def test_savgol_is_exact_for_cubics_including_edges():
    t = np.linspace(0.0, 2.0, 201)
    y = np.stack([1.0 - 2.0 * t + 0.5 * t ** 2 - 0.3 * t ** 3, 3.0 * t ** 3], axis=1)
    vel = np.stack([-2.0 + t - 0.9 * t ** 2, 9.0 * t ** 2], axis=1)
    acc = np.stack([1.0 - 1.8 * t, 18.0 * t], axis=1)
    pos_est, vel_est, acc_est = savgol_derivatives(y, 0.01, 31, 3)
    np.testing.assert_allclose(pos_est, y, atol=1e-9)
    np.testing.assert_allclose(vel_est, vel, atol=1e-7)
    np.testing.assert_allclose(acc_est, acc, atol=1e-5)


def test_unsorted_and_duplicate_timestamps_give_same_demo():
    t, y = noisy_recording()
    reference = preprocess(t, y)
    order = np.random.default_rng(5).permutation(t.shape[0])
    t_mixed = np.concatenate([t[order], t[:20]])
    y_mixed = np.concatenate([y[order], y[:20]])
    mixed = preprocess(t_mixed, y_mixed)
    np.testing.assert_allclose(mixed.pos, reference.pos, atol=1e-12)
    assert mixed.t_start == pytest.approx(reference.t_start)


def test_duplicate_timestamps_are_averaged():
    # y = 20 t except that t = 0.1 appears twice, with 1 and 3: their mean is on the line.
    t = np.array([0.0, 0.1, 0.1, 0.2, 0.3, 0.4, 0.5, 0.6])
    y = 20.0 * t
    y[1:3] = [1.0, 3.0]
    demo = preprocess(t, y, smooth_window_s=0.5, poly_order=2, trim=False,
                      min_duration_s=0.1)
    np.testing.assert_allclose(demo.pos[:, 0], 20.0 * demo.t, atol=1e-9)
    np.testing.assert_allclose(demo.vel[:, 0], 20.0, atol=1e-9)


def test_few_nonfinite_samples_are_dropped():
    t, y = noisy_recording()
    reference = preprocess(t, y)
    y_bad = y.copy()
    y_bad[100, 2] = np.nan
    y_bad[300, 0] = np.inf
    t_bad = t.copy()
    t_bad[400] = np.nan
    demo = preprocess(t_bad, y_bad)
    assert demo.t.shape[0] == pytest.approx(reference.t.shape[0], abs=2)
    truth = loading_motion(demo.t + demo.t_start - IDLE_BEFORE)
    assert np.sqrt(np.mean((demo.pos - truth) ** 2)) <= 1.5e-3


def test_many_nonfinite_samples_raise_with_count():
    t, y = noisy_recording()
    y = y.copy()
    y[::10, 1] = np.nan
    with pytest.raises(ValueError, match=r'66 of 651 samples contain NaN'):
        preprocess(t, y)


def test_no_motion_raises():
    t = np.arange(0.0, 3.0, 0.01)
    y = np.tile([6.0, 0.0, 2.0, 2.6], (t.shape[0], 1))
    y += np.random.default_rng(0).normal(0.0, 0.002, y.shape)
    with pytest.raises(ValueError, match='no motion found'):
        preprocess(t, y)


def test_too_short_raises():
    t = np.arange(0.0, 0.1, 0.01)
    with pytest.raises(ValueError, match='too short'):
        preprocess(t, np.outer(t, [1.0, 1.0, 1.0, 1.0]))
    # A 0.4 s motion inside 2.4 s of recording: after trimming it is below 1 s.
    t, y = synthetic_loading_demo(duration=0.4, idle_before=1.0, idle_after=1.0)
    with pytest.raises(ValueError, match='too short after trimming'):
        preprocess(t, y, min_duration_s=1.0)


def test_gap_raises():
    t, y = noisy_recording()
    keep = (t < 2.0) | (t > 2.8)
    with pytest.raises(ValueError, match='gap of 0.8'):
        preprocess(t[keep], y[keep])


@pytest.mark.parametrize('t, y, message', [
    (np.zeros((5, 2)), np.zeros((5, 4)), 't must be a 1-D array'),
    (np.arange(5.0), np.zeros((4, 4)), r'Y must have shape \(len\(t\), n_dims\)'),
    (np.arange(5.0), 'abc', 'numeric'),
])
def test_malformed_input_raises(t, y, message):
    with pytest.raises(ValueError, match=message):
        preprocess(t, y)


def test_trim_considers_bucket_angle_alone():
    # q moves while x, y, z are still: that is motion, not idle time.
    t = np.arange(0.0, 6.0, 0.01)
    y = np.tile([6.0, 0.0, 2.0, 2.6], (t.shape[0], 1))
    late = t > 4.0
    y[late, 3] = 2.6 - 0.8 * np.clip((t[late] - 4.0) / 1.0, 0.0, 1.0) ** 2
    xyz = np.clip((t - 1.0) / 2.0, 0.0, 1.0)
    y[:, 0] -= 3.0 * xyz ** 2 * (3.0 - 2.0 * xyz)
    demo = preprocess(t, y)
    assert demo.t_start + demo.duration > 4.9
