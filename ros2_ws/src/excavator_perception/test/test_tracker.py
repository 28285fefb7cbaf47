"""The estimator's state without ROS: scan grouping, stereo pairing, prior ageing, fusion
gating and forgetting (excavator_perception.tracker). Wall time is a fake clock here."""
import math
import threading

from excavator_perception.tracker import aged, TrackerConfig, TruckTracker
from excavator_perception.truck import Estimate
import numpy as np
import pytest

TOPICS = ('scan/upper', 'scan/lower')


def est(x=5.0, y=3.0, yaw=0.2, stamp=0.0, source='lasers', std=(0.01, 0.01, 0.002)):
    return Estimate(x, y, yaw, 0.0, np.diag(np.square(std)), 1e-4, stamp, source)


class Clock:
    """A wall clock that moves only when told to."""

    def __init__(self, t=0.0):
        self.t = t

    def __call__(self):
        return self.t


@pytest.fixture
def clock():
    return Clock()


@pytest.fixture
def tracker():
    return TruckTracker(TOPICS, TrackerConfig())


def sweep(tracker, t, clock, topics=TOPICS):
    for topic in topics:
        tracker.add_scan(topic, t, f'{topic}@{t}', clock())


# --- scan grouping ---------------------------------------------------------------------------
def test_a_complete_sweep_is_ready_at_once(tracker, clock):
    sweep(tracker, 1.0, clock)
    s = tracker.next_sweep(clock, timeout=0.0)
    assert s.t == 1.0 and s.arrival == clock.t
    assert s.scans == {'scan/upper': 'scan/upper@1.0', 'scan/lower': 'scan/lower@1.0'}
    assert tracker.next_sweep(clock, timeout=0.0) is None  # taken once


def test_a_partial_sweep_waits_scan_sync_for_its_partner(tracker, clock):
    sweep(tracker, 1.0, clock, topics=TOPICS[:1])
    assert tracker.next_sweep(clock, timeout=0.0) is None
    clock.t += 0.5 * tracker.cfg.scan_sync
    assert tracker.next_sweep(clock, timeout=0.0) is None
    clock.t += 0.5 * tracker.cfg.scan_sync + 1e-9
    s = tracker.next_sweep(clock, timeout=0.0)
    assert s.t == 1.0 and list(s.scans) == ['scan/upper']


def test_the_newest_sweep_is_taken_and_older_ones_dropped(tracker, clock):
    for t in (1.000, 1.025, 1.050):
        sweep(tracker, t, clock)
    sweep(tracker, 1.075, clock, topics=TOPICS[1:])  # not complete, not yet waited for
    s = tracker.next_sweep(clock, timeout=0.0)
    assert s.t == 1.050
    assert tracker.take_stats()['lasers'].dropped == 2
    clock.t += tracker.cfg.scan_sync + 1e-9
    assert tracker.next_sweep(clock, timeout=0.0).t == 1.075


def test_pending_sweeps_are_bounded(tracker, clock):
    for i in range(20):
        sweep(tracker, 1.0 + 0.025 * i, clock, topics=TOPICS[:1])
    assert tracker.take_stats()['lasers'].dropped == 20 - tracker.cfg.max_pending


def test_a_waiting_laser_thread_wakes_for_a_sweep_and_for_stop(tracker):
    got = []
    th = threading.Thread(target=lambda: got.append(tracker.next_sweep(lambda: 0.0)))
    th.start()
    sweep(tracker, 2.0, lambda: 0.0)
    th.join(timeout=10.0)
    assert not th.is_alive() and got[0].t == 2.0
    th = threading.Thread(target=lambda: got.append(tracker.next_sweep(lambda: 0.0)))
    th.start()
    tracker.stop()
    th.join(timeout=10.0)
    assert not th.is_alive() and got[1] is None


# --- stereo pairing --------------------------------------------------------------------------
def test_images_of_one_stamp_make_a_pair_with_the_newest_infos(tracker):
    tracker.add_info('left', 'info-l')
    tracker.add_image('left', 1.0, 'L1', 50.0)
    assert tracker.next_pair(timeout=0.0) is None  # no partner yet
    tracker.add_info('right', 'info-r')
    tracker.add_image('right', 1.0, 'R1', 50.1)
    p = tracker.next_pair(timeout=0.0)
    assert (p.t, p.left, p.right, p.infos, p.arrival) == (1.0, 'L1', 'R1',
                                                          ('info-l', 'info-r'), 50.0)
    assert tracker.next_pair(timeout=0.0) is None  # taken once


def test_an_image_without_a_partner_is_dropped_for_a_newer_pair(tracker):
    tracker.add_image('left', 1.0, 'L1', 0.0)
    tracker.add_image('right', 1.1, 'R2', 0.0)  # the left image of 1.1 is still to come
    assert tracker.next_pair(timeout=0.0) is None
    tracker.add_image('left', 1.1, 'L2', 0.0)
    p = tracker.next_pair(timeout=0.0)
    assert (p.t, p.left, p.right) == (1.1, 'L2', 'R2') and p.infos == (None, None)
    assert tracker.take_stats()['stereo'].dropped == 1


def test_a_newer_image_replaces_the_older_one_of_its_side(tracker):
    tracker.add_image('left', 1.0, 'L1', 0.0)
    tracker.add_image('left', 1.1, 'L2', 0.0)
    tracker.add_image('right', 1.1, 'R2', 0.0)
    assert tracker.next_pair(timeout=0.0).left == 'L2'


# --- rate and latency ------------------------------------------------------------------------
def test_sweeps_come_at_most_at_rate_and_late_ones_are_dropped(tracker, clock):
    assert tracker.laser_turn(1.0, clock(), clock()).go
    turn = tracker.laser_turn(1.025, clock(), clock())  # 40 Hz scans, 20 Hz rate
    assert not turn.go and turn.reason == 'rate'
    turn = tracker.laser_turn(1.05, clock() - 0.2, clock())  # waited 0.2 s > max_latency
    assert not turn.go and turn.reason == 'late' and turn.waited == pytest.approx(0.2)
    assert tracker.laser_turn(1.075, clock(), clock()).go  # the late one did not count
    tracker.configure(rate=5.0)
    assert not tracker.laser_turn(1.2, clock(), clock()).go
    assert tracker.laser_turn(1.275, clock(), clock()).go


def test_pairs_come_at_most_at_stereo_rate(tracker):
    assert tracker.stereo_due(1.0)
    tracker.stereo_turn(1.0)
    assert not tracker.stereo_due(1.1)  # 10 Hz images, 5 Hz stereo rate
    assert tracker.stereo_due(1.2)


# --- prior ageing ----------------------------------------------------------------------------
def test_a_prior_goes_stale_after_the_age_limit():
    e = est(stamp=10.0)
    assert aged(e, 10.0, 2.0) is e and aged(e, 12.0, 2.0) is e
    assert aged(e, 12.01, 2.0) is None
    assert aged(e, 9.99, 2.0) is None  # from the future: time jumped back
    assert aged(None, 10.0, 2.0) is None


def test_the_lasers_prior_is_their_own_estimate_while_it_is_fresh(tracker, clock):
    tracker.laser_turn(10.0, clock(), clock())
    mine = est(stamp=10.0)
    tracker.laser_estimate(mine)
    max_age = tracker.cfg.prior_max_age
    assert tracker.laser_turn(10.5, clock(), clock()).prior is mine
    assert tracker.laser_turn(10.0 + max_age, clock(), clock()).prior is mine
    assert tracker.laser_turn(10.1 + max_age, clock(), clock()).prior is None


def test_without_a_laser_estimate_a_fresh_stereo_one_seeds_the_lasers(tracker, clock):
    tracker.stereo_due(10.0)
    turn = tracker.stereo_turn(10.0)
    assert turn.prior is None and turn.view is None
    stereo = est(stamp=10.0, source='stereo')
    assert tracker.stereo_estimate(stereo, turn.epoch) is stereo  # no lasers: published
    assert tracker.laser_turn(10.5, clock(), clock()).prior is stereo
    assert tracker.laser_turn(12.5, clock(), clock()).prior is None


def test_a_stereo_fit_is_seeded_by_its_own_or_the_published_estimate(tracker, clock):
    tracker.laser_turn(10.0, clock(), clock())
    published, _ = tracker.laser_estimate(est(stamp=10.0))
    turn = tracker.stereo_turn(10.2)
    assert turn.prior is published and turn.view.stamp == 10.0
    stereo = est(stamp=10.2, source='stereo')
    assert tracker.stereo_estimate(stereo, turn.epoch) is None  # the lasers publish
    turn = tracker.stereo_turn(10.4)
    assert turn.prior is stereo
    # The laser estimate decides that the truck is out of view only while it is young.
    assert turn.view is not None
    view_age = tracker.cfg.view_max_age
    assert tracker.stereo_turn(10.0 + view_age + 0.01).view is None
    tracker.configure(view_max_age=1.0)
    assert tracker.stereo_turn(10.0 + 0.9).view is not None
    tracker.configure(stereo_skip_out_of_view=False)
    assert tracker.stereo_turn(10.0 + 0.9).view is None


# --- fusion gating ---------------------------------------------------------------------------
def _stereo_then_lasers(tracker, clock, stereo, laser):
    tracker.stereo_due(stereo.stamp)
    turn = tracker.stereo_turn(stereo.stamp)
    tracker.stereo_estimate(stereo, turn.epoch)
    tracker.laser_turn(laser.stamp, clock(), clock())
    return tracker.laser_estimate(laser)


def test_agreeing_estimates_are_fused(tracker, clock):
    stereo = est(x=5.02, stamp=10.0, source='stereo', std=(0.02, 0.02, 0.004))
    laser = est(x=5.00, stamp=10.3)
    out, how = _stereo_then_lasers(tracker, clock, stereo, laser)
    assert how == 'fused' and out.source == 'fused' and out.stamp == 10.3
    assert 5.0 < out.x < 5.01  # nearer the more certain lasers
    assert out.cov[0, 0] < laser.cov[0, 0]


def test_an_outlier_is_rejected_by_the_gate(tracker, clock):
    stereo = est(x=5.5, stamp=10.0, source='stereo', std=(0.02, 0.02, 0.004))
    laser = est(x=5.0, stamp=10.3)
    out, how = _stereo_then_lasers(tracker, clock, stereo, laser)
    assert 'disagree' in how and out.source == 'lasers' and out.x == 5.0
    assert out.stamp == 10.3
    # The kept estimate is a copy: the stereo estimate keeps its own stamp.
    assert tracker.estimates()['stereo'].stamp == 10.0


def test_a_stereo_estimate_older_than_stereo_max_age_is_not_fused(tracker, clock):
    stereo = est(x=5.02, stamp=10.0, source='stereo')
    laser = est(x=5.00, stamp=10.0 + tracker.cfg.stereo_max_age + 0.05)
    out, how = _stereo_then_lasers(tracker, clock, stereo, laser)
    assert how == 'one sensor' and out.x == 5.0 and out.source == 'lasers'


def test_stereo_is_published_alone_only_while_the_lasers_are_silent(tracker, clock):
    tracker.laser_turn(10.0, clock(), clock())
    tracker.laser_estimate(est(stamp=10.0))
    timeout = tracker.cfg.scan_timeout
    for t, alone in ((10.0 + 0.5 * timeout, False), (10.0 + 1.5 * timeout, True)):
        tracker.stereo_due(t)
        turn = tracker.stereo_turn(t)
        e = est(stamp=t, source='stereo')
        assert (tracker.stereo_estimate(e, turn.epoch) is e) == alone, t
    assert tracker.estimates()['published'].source == 'stereo'


# --- forgetting ------------------------------------------------------------------------------
def test_a_jump_back_in_scan_time_forgets_every_estimate(tracker, clock):
    tracker.laser_turn(50.0, clock(), clock())
    tracker.laser_estimate(est(stamp=50.0))
    turn = tracker.stereo_turn(50.1)  # a stereo fit is running while time jumps back
    back = tracker.laser_turn(1.0, clock(), clock())
    assert back.forgot and back.go and back.prior is None
    assert tracker.estimates() == {'lasers': None, 'stereo': None, 'published': None}
    # The stereo fit of the old time comes back: it is dropped, not published or fused.
    assert tracker.stereo_estimate(est(stamp=50.1, source='stereo'), turn.epoch) is None
    assert tracker.estimates()['stereo'] is None
    assert not tracker.laser_turn(1.05, clock(), clock()).forgot


def test_a_jump_back_in_image_time_forgets_the_stereo_estimate(tracker):
    tracker.stereo_due(50.0)
    turn = tracker.stereo_turn(50.0)
    tracker.stereo_estimate(est(stamp=50.0, source='stereo'), turn.epoch)
    assert tracker.stereo_due(1.0)  # earlier than the last pair: due again, from scratch
    assert tracker.estimates()['stereo'] is None
    assert tracker.stereo_turn(1.0).prior is None


# --- configuration and counters --------------------------------------------------------------
def test_the_config_is_changed_while_running_and_counters_restart(tracker):
    tracker.configure(joint_timeout=0.3, fuse_gate=9.0)
    assert tracker.cfg.joint_timeout == 0.3 and tracker.cfg.fuse_gate == 9.0
    tracker.count('lasers', 'count', 0.01)
    tracker.count('lasers', 'rejected')
    stats = tracker.take_stats()
    assert (stats['lasers'].count, stats['lasers'].rejected) == (1, 1)
    assert 'latency p50 10 ms' in stats['lasers'].line('lasers', 1.0)
    assert tracker.take_stats()['lasers'].count == 0


def test_joints_are_looked_up_at_a_stamp(tracker):
    assert tracker.joints_at(1.0) == (None, None)
    tracker.add_joints(1.0, np.zeros(4))
    tracker.add_joints(1.01, np.full(4, 0.01))
    q, newest = tracker.joints_at(1.005)
    assert newest == 1.01 and np.allclose(q, 0.005)
    assert math.isclose(newest, 1.01)
