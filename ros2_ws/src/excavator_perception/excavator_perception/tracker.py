"""The estimator's state, with one owner: scan grouping, stereo pairing, prior ageing, fusion.

`TruckTracker` holds everything that the estimator's threads share: the pending scans and
images, the joint history, the last estimate of each sensor, the last published one, and the
counters of the log line. It holds its own lock around every access, so that the executor's
callbacks (which add inputs) and the laser and stereo threads (which take them, fit, and hand
back their estimates) may call it at the same time. Nothing it returns is shared with it
afterwards: inputs are handed over once, and Estimates are never changed in place (a new one
is made with `dataclasses.replace`).

Times: `t` and stamps are sim time [s] (the data's stamps); `now` and arrivals are wall time
[s] (time.monotonic), used only for the scan grouping's wait and the latency check.

Scan grouping: the scans of one sweep share a stamp. A sweep is ready when every scan topic has
brought its scan, or when `scan_sync` of wall time has passed since its first scan came. The
newest ready sweep is taken; older pending ones are dropped (counted).

Stereo pairing: the newest left and right images are kept. A pair is two images of one stamp;
when the stamps differ, the older image is dropped (counted) and its partner is awaited.

Prior ageing: an estimate seeds the next fit only while `0 <= t - stamp <= prior_max_age`; the
lasers' own last estimate, else the stereo one. A laser estimate decides that the truck is out
of the cameras' view only while it is younger than `view_max_age`.

Fusion gating: a laser estimate is fused with the stereo estimate when that one is at most
`stereo_max_age` old (truck.fuse: an information-weighted mean, or, beyond the Mahalanobis
gate `fuse_gate`, the more certain of the two). Stereo estimates are published on their own
only when no laser estimate has been published for `scan_timeout`.

Forgetting: when the scans' sim time jumps back (a reset, a replayed bag), every estimate is
forgotten; when the images' time jumps back, the stereo ones are.
"""
from dataclasses import dataclass, field, replace
import math
import threading
import time
from typing import Any, Callable, Dict, List, Optional, Sequence, Tuple

import numpy as np

from .machine import JointHistory
from .truck import Estimate, fuse

SOURCES = ('lasers', 'stereo')


@dataclass
class TrackerConfig:
    """What the tracker decides with; the node's parameters of the same names."""

    rate: float = 20.0              # [Hz] of sim time, most laser estimates
    max_latency: float = 0.1        # [s] wall: scans that waited longer are dropped
    scan_sync: float = 0.02         # [s] wall: wait for the other scans of a stamp
    scan_timeout: float = 0.5       # [s] sim: then stereo estimates are published alone
    stereo_rate: float = 5.0        # [Hz] of sim time, most stereo estimates
    stereo_max_age: float = 1.0     # [s] sim: older stereo estimates are not fused
    prior_max_age: float = 2.0      # [s] sim: older estimates do not seed a fit
    view_max_age: float = 0.5       # [s] sim: older laser estimates do not skip stereo pairs
    stereo_skip_out_of_view: bool = True
    fuse_gate: float = 16.3         # Mahalanobis^2 above which two estimates disagree
    joint_timeout: float = 0.1      # [s] sim: extrapolation of the joint history
    max_pending: int = 8            # sweeps kept waiting at most


@dataclass
class Sweep:
    """The scans of one stamp, taken by the laser thread."""

    t: float                        # [s] sim time of the scans
    scans: Dict[str, Any]           # topic -> message
    arrival: float                  # [s] wall time the first of them came


@dataclass
class Pair:
    """Two images of one stamp and the newest camera infos, taken by the stereo thread."""

    t: float                        # [s] sim time of the images
    left: Any
    right: Any
    infos: Tuple[Any, Any]          # (left, right); None where none came yet
    arrival: float                  # [s] wall time the left image came


@dataclass
class LaserTurn:
    """The tracker's answer to a sweep: go (fit it) or why not, and the fit's prior."""

    go: bool
    reason: str = ''                # 'rate' (too soon) or 'late' (waited too long)
    waited: float = 0.0             # [s] wall time the sweep waited
    forgot: bool = False            # sim time jumped back: every estimate was forgotten
    prior: Optional[Estimate] = None


@dataclass
class StereoTurn:
    """The prior of a stereo fit, and the laser estimate that may say the truck is unseen."""

    prior: Optional[Estimate] = None
    view: Optional[Estimate] = None  # None: do not skip the pair
    epoch: int = 0                   # to hand back with the estimate


@dataclass
class Stats:
    """Counts and wall latencies [s] of one kind of output, for the periodic log line."""

    latencies: List[float] = field(default_factory=list)
    count: int = 0
    rejected: int = 0
    dropped: int = 0
    skipped: int = 0

    def line(self, name: str, period: float) -> str:
        lat = np.array(self.latencies) * 1e3
        text = (f'{name}: {self.count} estimates ({self.count / period:.1f} /s), '
                f'{self.rejected} fits rejected, {self.dropped} inputs dropped')
        if self.skipped:
            text += f', {self.skipped} skipped (truck out of view)'
        if lat.size:
            text += (f', latency p50 {np.percentile(lat, 50):.0f} ms, p95 '
                     f'{np.percentile(lat, 95):.0f} ms, max {lat.max():.0f} ms')
        return text


def aged(est: Optional[Estimate], t: float, max_age: float) -> Optional[Estimate]:
    """`est` if it is at most `max_age` [s] older than `t` (and not newer), else None."""
    if est is not None and 0.0 <= t - est.stamp <= max_age:
        return est
    return None


class TruckTracker:
    """The one owner of the estimator's shared state; every method takes its lock."""

    def __init__(self, topics: Sequence[str], config: Optional[TrackerConfig] = None):
        self.topics = tuple(topics)
        self.cfg = replace(config) if config is not None else TrackerConfig()
        self._lock = threading.Lock()
        self._scan_cv = threading.Condition(self._lock)
        self._pair_cv = threading.Condition(self._lock)
        self._stopped = False
        self._scans: Dict[float, Dict[str, Tuple[Any, float]]] = {}
        self._images: Dict[str, Tuple[float, Any, float]] = {}
        self._infos: Dict[str, Any] = {}
        self._joints = JointHistory(max_extrapolation=self.cfg.joint_timeout)
        self._laser: Optional[Estimate] = None       # the lasers' last estimate
        self._stereo: Optional[Estimate] = None      # the stereo's last estimate
        self._published: Optional[Estimate] = None   # the last truck/pose
        self._laser_t = -math.inf                    # sim time of the last sweep fitted
        self._stereo_t = -math.inf                   # sim time of the last pair used
        self._laser_publish = -math.inf              # sim time of the last laser publication
        self._epoch = 0                              # one more at each forgetting
        self._stats = {s: Stats() for s in SOURCES}

    # --- configuration and stopping ---------------------------------------------------------
    def configure(self, **changes: Any) -> None:
        """Change fields of the config (parameters set while running)."""
        with self._lock:
            self.cfg = replace(self.cfg, **changes)
            self._joints.max_extrapolation = self.cfg.joint_timeout

    def stop(self) -> None:
        """Wake every waiting thread; from now on next_sweep and next_pair return None."""
        with self._lock:
            self._stopped = True
            self._scan_cv.notify_all()
            self._pair_cv.notify_all()

    # --- inputs (the executor's callbacks) --------------------------------------------------
    def add_scan(self, topic: str, t: float, msg: Any, arrival: float) -> None:
        with self._lock:
            self._scans.setdefault(t, {})[topic] = (msg, arrival)
            while len(self._scans) > self.cfg.max_pending:
                del self._scans[min(self._scans)]
                self._stats['lasers'].dropped += 1
            self._scan_cv.notify()

    def add_image(self, side: str, t: float, msg: Any, arrival: float) -> None:
        with self._lock:
            self._images[side] = (t, msg, arrival)
            self._pair_cv.notify()

    def add_info(self, side: str, msg: Any) -> None:
        with self._lock:
            self._infos[side] = msg

    def add_joints(self, t: float, q: np.ndarray) -> None:
        with self._lock:
            self._joints.add(t, q)

    def joints_at(self, t: float) -> Tuple[Optional[np.ndarray], Optional[float]]:
        """The joints at sim time `t` (None if the history does not cover it), and the stamp
        [s] of the newest joint state (None if there is none)."""
        with self._lock:
            newest = self._joints.latest()
            return self._joints.at(t), None if newest is None else newest[0]

    # --- scan grouping ----------------------------------------------------------------------
    def _ready_sweep(self, now: float) -> Optional[Sweep]:
        for t in sorted(self._scans, reverse=True):
            group = self._scans[t]
            first = min(a for _, a in group.values())
            if len(group) >= len(self.topics) or now - first >= self.cfg.scan_sync:
                del self._scans[t]
                older = [s for s in self._scans if s < t]
                for s in older:
                    del self._scans[s]
                self._stats['lasers'].dropped += len(older)
                return Sweep(t, {k: m for k, (m, _) in group.items()}, first)
        return None

    def next_sweep(self, clock: Callable[[], float],
                   timeout: Optional[float] = None) -> Optional[Sweep]:
        """The newest ready sweep, waiting for one up to `timeout` [s] wall (None: until
        stop()); None on time-out or stop. `clock()` is the wall time now [s]."""
        deadline = None if timeout is None else clock() + timeout
        with self._scan_cv:
            while not self._stopped:
                now = clock()
                sweep = self._ready_sweep(now)
                if sweep is not None:
                    return sweep
                if deadline is not None and now >= deadline:
                    return None
                # A partial sweep becomes ready by time alone: look again soon.
                wait = min(self.cfg.scan_sync, 0.01) if self._scans else 0.2
                if deadline is not None:
                    wait = min(wait, deadline - now)
                self._scan_cv.wait(max(wait, 1e-3))
        return None

    # --- stereo pairing ---------------------------------------------------------------------
    def _ready_pair(self) -> Optional[Pair]:
        left, right = self._images.get('left'), self._images.get('right')
        if left is None or right is None:
            return None
        if left[0] == right[0]:
            del self._images['left'], self._images['right']
            infos = (self._infos.get('left'), self._infos.get('right'))
            return Pair(left[0], left[1], right[1], infos, left[2])
        # One side is newer: drop the older one, wait for its partner.
        del self._images['left' if left[0] < right[0] else 'right']
        self._stats['stereo'].dropped += 1
        return None

    def next_pair(self, timeout: Optional[float] = None,
                  clock: Callable[[], float] = time.monotonic) -> Optional[Pair]:
        """The newest pair of images, waiting up to `timeout` [s] wall (None: until stop());
        None on time-out or stop."""
        deadline = None if timeout is None else clock() + timeout
        with self._pair_cv:
            while not self._stopped:
                pair = self._ready_pair()
                if pair is not None:
                    return pair
                wait = 0.2
                if deadline is not None:
                    wait = deadline - clock()
                    if wait <= 0.0:
                        return None
                self._pair_cv.wait(min(wait, 0.2))
        return None

    # --- the lasers -------------------------------------------------------------------------
    def _forget(self) -> None:
        self._laser = self._stereo = self._published = None
        self._epoch += 1
        self._laser_t = self._stereo_t = self._laser_publish = -math.inf

    def laser_turn(self, t: float, arrival: float, now: float) -> LaserTurn:
        """Whether to fit the sweep of sim time `t` that came at wall time `arrival`, and the
        prior to seed it with. A sweep earlier than the last one forgets every estimate."""
        with self._lock:
            forgot = t < self._laser_t
            if forgot:  # time jumped back: a reset or a replayed bag
                self._forget()
            if t - self._laser_t < 1.0 / self.cfg.rate - 1e-6:
                return LaserTurn(False, 'rate', forgot=forgot)
            waited = now - arrival
            if waited > self.cfg.max_latency:
                self._stats['lasers'].dropped += 1
                return LaserTurn(False, 'late', waited, forgot)
            self._laser_t = t
            prior = aged(self._laser, t, self.cfg.prior_max_age) or \
                aged(self._stereo, t, self.cfg.prior_max_age)
            return LaserTurn(True, '', waited, forgot, prior)

    def laser_estimate(self, est: Estimate) -> Tuple[Estimate, str]:
        """Take the lasers' estimate; return what to publish as the truck's pose (stamped with
        the scans' stamp) and how it was made ('one sensor', 'fused', or why they disagree)."""
        with self._lock:
            self._laser = est
            stereo = aged(self._stereo, est.stamp, self.cfg.stereo_max_age)
            out, how = fuse(est, stereo, self.cfg.fuse_gate)
            out = replace(out, stamp=est.stamp)
            self._published = out
            self._laser_publish = est.stamp
            return out, how

    # --- stereo -----------------------------------------------------------------------------
    def stereo_due(self, t: float) -> bool:
        """Whether a pair of sim time `t` is due (stereo_rate). A pair earlier than the last
        one used forgets the stereo estimates."""
        with self._lock:
            if t < self._stereo_t:
                self._stereo = None
                self._stereo_t = -math.inf
            return t - self._stereo_t >= 1.0 / self.cfg.stereo_rate - 1e-6

    def stereo_turn(self, t: float) -> StereoTurn:
        """A usable pair of sim time `t` is being fitted: its prior (the stereo's own last
        estimate, else the last published one), and the laser estimate, when young enough, by
        which the pair may be skipped if it puts the truck out of view."""
        with self._lock:
            self._stereo_t = t
            cfg = self.cfg
            view = aged(self._laser, t, cfg.view_max_age) if cfg.stereo_skip_out_of_view \
                else None
            prior = aged(self._stereo, t, cfg.prior_max_age) or \
                aged(self._published, t, cfg.prior_max_age)
            return StereoTurn(prior, view, self._epoch)

    def stereo_estimate(self, est: Estimate, epoch: int) -> Optional[Estimate]:
        """Take the stereo estimate fitted in the turn of `epoch` (StereoTurn.epoch); return it
        if it is to be published as the truck's pose (no laser estimate for scan_timeout), else
        None (the lasers will fuse it). An estimate from before a forgetting is dropped."""
        with self._lock:
            if epoch != self._epoch:
                return None  # the lasers forgot everything while it was being fitted
            self._stereo = est
            if est.stamp - self._laser_publish > self.cfg.scan_timeout:
                self._published = est
                return est
            return None

    # --- what is known, for logs and tests --------------------------------------------------
    def estimates(self) -> Dict[str, Optional[Estimate]]:
        with self._lock:
            return {'lasers': self._laser, 'stereo': self._stereo,
                    'published': self._published}

    # --- counters ---------------------------------------------------------------------------
    def count(self, source: str, what: str, latency: Optional[float] = None) -> None:
        """Add one to a counter ('count', 'rejected', 'dropped', 'skipped') of a source, and
        a wall latency [s] if given."""
        with self._lock:
            s = self._stats[source]
            setattr(s, what, getattr(s, what) + 1)
            if latency is not None:
                s.latencies.append(latency)

    def take_stats(self) -> Dict[str, Stats]:
        """The counters since the last call; they start again from zero."""
        with self._lock:
            out, self._stats = self._stats, {s: Stats() for s in SOURCES}
            return out
