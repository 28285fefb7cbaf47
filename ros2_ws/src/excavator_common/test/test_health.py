"""The diagnostics' monitors judge rates, latencies and drops against their limits."""
from excavator_common.health import DropCounter, ERROR, LatencyMonitor, OK, RateMonitor
from excavator_common.health import STALE, WARN, worst
import pytest


def _feed(monitor, hz, t0, t1):
    t = t0
    while t <= t1 + 1e-9:
        monitor.tick(t)
        t += 1.0 / hz


def test_a_rate_at_its_expected_value_is_ok_and_a_low_one_warns_then_errs():
    r = RateMonitor('scans', expected_hz=40.0)
    _feed(r, 40.0, 0.0, 3.0)
    assert r.status(3.0).level == OK and abs(r.rate(3.0) - 40.0) < 1.0
    r = RateMonitor('scans', expected_hz=40.0)
    _feed(r, 28.0, 0.0, 3.0)  # 70 %: below the 80 % warning line
    assert r.status(3.0).level == WARN
    r = RateMonitor('scans', expected_hz=40.0)
    _feed(r, 10.0, 0.0, 3.0)
    s = r.status(3.0)
    assert s.level == ERROR and '10.0 Hz' in s.message


def test_an_input_that_stops_goes_stale_and_a_reset_clears_the_window():
    r = RateMonitor('joints', expected_hz=100.0, window_s=1.0)
    assert r.status(0.0).level == STALE  # nothing yet
    _feed(r, 100.0, 0.0, 2.0)
    assert r.status(2.0).level == OK
    assert r.status(3.5).level == STALE  # 1.5 s of sim time without input
    r.tick(0.1)  # sim time jumped back: a reset
    assert r.status(0.1).level == STALE  # one sample: no rate yet, the old window is gone
    _feed(r, 100.0, 0.11, 1.0)
    assert r.status(1.0).level == OK


def test_latency_levels_follow_the_p95():
    m = LatencyMonitor('fit', warn_s=0.1, error_s=0.5)
    assert m.status().level == OK and 'no samples' in m.status().message
    for _ in range(100):
        m.add(0.02)
    assert m.status().level == OK
    for _ in range(20):
        m.add(0.3)  # more than 5 % of the samples are slow
    assert m.status().level == WARN
    for _ in range(200):
        m.add(0.9)
    s = m.status()
    assert s.level == ERROR and s.values['max [ms]'] == '900.0'


def test_drops_warn_from_the_first_and_name_the_last_reason():
    d = DropCounter('refused commands', warn=1, error=5)
    assert d.status().level == OK
    d.add('NaN in effort 2')
    s = d.status()
    assert s.level == WARN and 'NaN in effort 2' in s.message
    for _ in range(4):
        d.add('wrong length')
    assert d.status().level == ERROR
    # What happened to them is said in the message and the value's key; a counter that only
    # counts answers (warn never reached) stays OK.
    r = DropCounter('requests', warn=2**31, word='refused')
    r.add('unknown primitive')
    s = r.status()
    assert s.level == OK and s.message.startswith('1 refused') and s.values['refused'] == '1'


def test_worst_and_bad_limits():
    r_ok = RateMonitor('a', 1.0)
    _feed(r_ok, 1.0, 0.0, 2.0)
    assert worst([r_ok.status(2.0)]) == OK
    assert worst([RateMonitor('b', 1.0).status(0.0)]) == STALE
    assert worst([RateMonitor('b', 1.0).status(0.0), DropCounter('c').status()]) == OK
    with pytest.raises(ValueError):
        RateMonitor('x', 0.0)
    with pytest.raises(ValueError):
        LatencyMonitor('x', 0.5, 0.1)
