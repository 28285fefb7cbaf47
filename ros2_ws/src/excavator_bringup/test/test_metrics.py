"""Tests of the load metrics and outputs (no ROS)."""
import math

from excavator_bringup.metrics import judge, LoadMetrics, pose_error, summarize, Thresholds
from excavator_bringup.metrics import tracking
from excavator_bringup.outputs import plot_paths
import numpy as np
import pytest


def test_tracking_compares_at_the_same_sim_times():
    plan_t = np.linspace(0.0, 4.0, 401)
    plan = np.column_stack([plan_t, np.zeros_like(plan_t), np.ones_like(plan_t),
                            np.full_like(plan_t, 2.0)])
    times = 10.0 + np.linspace(-1.0, 5.0, 601)          # the plan starts at t = 10 s
    task = np.column_stack([times - 10.0, np.full_like(times, 0.03), np.ones_like(times),
                            np.full_like(times, 2.01)])
    tr = tracking(10.0, plan_t, plan, times, task)
    assert tr['n'] == 401 and tr['rms'] == pytest.approx(0.03) and tr['max'] == pytest.approx(0.03)
    assert tr['pitch_rms'] == pytest.approx(0.01)
    late = tracking(10.5, plan_t, plan, times, task)     # wrong alignment shows as error
    assert late['rms'] > 0.4


def _good() -> LoadMetrics:
    return LoadMetrics(final_error=0.01, delivered=0.99, spilled=0.0, least_clearance=0.3,
                       max_contacts=0)


def test_a_good_load_succeeds():
    m = judge(_good(), Thresholds())
    assert m.success and not m.reasons and m.failed_step == ''


@pytest.mark.parametrize('change, step', [
    (dict(final_error=0.2), 'control'), (dict(max_contacts=3), 'clearance'),
    (dict(least_clearance=-0.01), 'clearance'), (dict(delivered=0.5), 'payload'),
    (dict(spilled=0.2), 'payload'), (dict(delivered=math.nan), 'payload'),
])
def test_each_threshold_fails_a_load(change, step):
    m = _good()
    for key, value in change.items():
        setattr(m, key, value)
    m = judge(m, Thresholds())
    assert not m.success and m.failed_step == step and m.reasons


def test_summaries_and_pose_errors():
    s = summarize([1.0, 2.0, 3.0, math.nan])
    assert s['n'] == 3 and s['median'] == 2.0 and s['max'] == 3.0
    e = pose_error((1.0, 6.0, math.pi - 0.01), (1.03, 6.04, -math.pi + 0.01))
    assert e['position'] == pytest.approx(0.05) and e['yaw'] == pytest.approx(0.02)
    assert math.isnan(pose_error((0, 0, 0), None)['position'])


def test_the_paths_plot_is_written(tmp_path):
    plan = np.column_stack([np.linspace(6, 1, 50), np.linspace(0, 6, 50),
                            np.full(50, 4.0), np.full(50, 2.0)])
    png = plot_paths(tmp_path / 'p.png', [plan], plan + 0.01, (1.0, 6.0, 0.0),
                     (1.02, 6.01, 0.01), plan[-1])
    assert png.stat().st_size > 10_000
