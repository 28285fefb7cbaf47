"""What a node's diagnostics report, as plain numbers (no rclpy): rates, latencies, drops.

Each monitor keeps its own window of sim time and judges itself against limits it was given:

    rate = RateMonitor('scan rate', expected_hz=40.0)     # WARN below 80 %, ERROR below 50 %
    rate.tick(t)                                          # each input, at its sim time [s]
    lat = LatencyMonitor('fit latency', warn_s=0.1, error_s=0.5)
    lat.add(0.03)                                         # [s] of wall time per computation
    drops = DropCounter('refused commands', warn=1)       # WARN from the first drop
    drops.add('NaN in command 3')
    report = [m.status(now) for m in (rate, lat, drops)]  # Status(level, name, message, values)

Levels follow diagnostic_msgs/DiagnosticStatus: OK 0, WARN 1, ERROR 2, STALE 3. A rate with no
input yet, or none within its window, is STALE: the input stopped, or never came.
"""
from collections import deque
from dataclasses import dataclass, field
import math
from typing import Deque, Dict, List, Optional, Tuple

OK, WARN, ERROR, STALE = 0, 1, 2, 3
LEVEL_NAMES = {OK: 'OK', WARN: 'WARN', ERROR: 'ERROR', STALE: 'STALE'}


@dataclass
class Status:
    """One line of a node's diagnostics."""

    level: int
    name: str
    message: str
    values: Dict[str, str] = field(default_factory=dict)


def worst(statuses: List[Status]) -> int:
    """The worst level of several (STALE counts as worse than ERROR only when alone)."""
    levels = [s.level for s in statuses]
    if not levels:
        return OK
    real = [lv for lv in levels if lv != STALE]
    return max(real) if real else STALE


class RateMonitor:
    """The rate of an input over the last `window_s` of sim time, against its expected rate.

    WARN below `warn_fraction` of expected_hz, ERROR below `error_fraction`, STALE when no input
    came within the window (or none yet). Sim time that jumps back (a simulator reset) clears
    the window (an input stamped earlier than the last, or a `now` a window before it).
    """

    def __init__(self, name: str, expected_hz: float, warn_fraction: float = 0.8,
                 error_fraction: float = 0.5, window_s: float = 2.0):
        if not expected_hz > 0.0 or not window_s > 0.0:
            raise ValueError(f'{name}: expected_hz and window_s must be > 0')
        if not 0.0 <= error_fraction <= warn_fraction <= 1.0:
            raise ValueError(f'{name}: need 0 <= error_fraction <= warn_fraction <= 1')
        self.name = name
        self.expected_hz = float(expected_hz)
        self.warn_fraction = warn_fraction
        self.error_fraction = error_fraction
        self.window_s = float(window_s)
        self._times: Deque[float] = deque()
        self.count = 0

    def tick(self, t: float) -> None:
        if self._times and t < self._times[-1] - 1e-3:  # an input's stamps only go forward
            self._times.clear()
        self._times.append(float(t))
        self.count += 1

    def rate(self, now: float) -> Optional[float]:
        """[Hz] over the window ending at now; None with fewer than two inputs in it.

        `now` may lag the newest input's stamp a little (a node's clock follows /clock at its
        own rate); only a lag of more than the window counts as time that jumped back.
        """
        if self._times and now < self._times[-1] - self.window_s:
            self._times.clear()
        now = max(now, self._times[-1]) if self._times else now
        while self._times and self._times[0] < now - self.window_s:
            self._times.popleft()
        if len(self._times) < 2:
            return None
        span = max(now - self._times[0], self._times[-1] - self._times[0])
        return (len(self._times) - 1) / span if span > 0.0 else None

    def status(self, now: float) -> Status:
        hz = self.rate(now)
        values = {'expected [Hz]': f'{self.expected_hz:g}', 'received': str(self.count)}
        if hz is None:
            return Status(STALE, self.name, f'no input within {self.window_s:g} s of sim time',
                          values)
        values['rate [Hz]'] = f'{hz:.1f}'
        share = hz / self.expected_hz
        if share < self.error_fraction:
            level = ERROR
        elif share < self.warn_fraction:
            level = WARN
        else:
            level = OK
        return Status(level, self.name, f'{hz:.1f} Hz of {self.expected_hz:g} Hz expected',
                      values)


class LatencyMonitor:
    """Latencies [s] of the last `size` samples: WARN when the p95 exceeds warn_s, ERROR when
    it exceeds error_s."""

    def __init__(self, name: str, warn_s: float, error_s: float, size: int = 200):
        if not 0.0 < warn_s <= error_s:
            raise ValueError(f'{name}: need 0 < warn_s <= error_s')
        self.name = name
        self.warn_s = warn_s
        self.error_s = error_s
        self._samples: Deque[float] = deque(maxlen=size)

    def add(self, seconds: float) -> None:
        if math.isfinite(seconds):
            self._samples.append(float(seconds))

    def percentiles(self) -> Optional[Tuple[float, float, float]]:
        """(p50, p95, max) [s], or None without samples."""
        if not self._samples:
            return None
        s = sorted(self._samples)

        def pick(p: float) -> float:
            return s[min(len(s) - 1, int(round(p * (len(s) - 1))))]
        return pick(0.5), pick(0.95), s[-1]

    def status(self, now: float = 0.0) -> Status:
        p = self.percentiles()
        values = {'warn [s]': f'{self.warn_s:g}', 'error [s]': f'{self.error_s:g}'}
        if p is None:
            return Status(OK, self.name, 'no samples yet', values)
        p50, p95, top = p
        values.update({'p50 [ms]': f'{p50 * 1e3:.1f}', 'p95 [ms]': f'{p95 * 1e3:.1f}',
                       'max [ms]': f'{top * 1e3:.1f}'})
        level = ERROR if p95 > self.error_s else WARN if p95 > self.warn_s else OK
        return Status(level, self.name, f'p95 {p95 * 1e3:.1f} ms (warn above '
                      f'{self.warn_s * 1e3:g} ms)', values)


class DropCounter:
    """Inputs dropped or refused, with the last reason: WARN from `warn` drops, ERROR from
    `error` (0: never) within the node's life. `word` says what happened to them in the
    message and the value's key ('dropped', 'refused', 'failed', ...)."""

    def __init__(self, name: str, warn: int = 1, error: int = 0, word: str = 'dropped'):
        self.name = name
        self.warn = warn
        self.error = error
        self.word = word
        self.count = 0
        self.last_reason = ''

    def add(self, reason: str = '') -> None:
        self.count += 1
        self.last_reason = reason

    def status(self, now: float = 0.0) -> Status:
        values = {self.word: str(self.count)}
        if self.count == 0:
            return Status(OK, self.name, f'none {self.word}', values)
        if self.last_reason:
            values['last reason'] = self.last_reason
        level = ERROR if self.error and self.count >= self.error else \
            WARN if self.count >= self.warn else OK
        return Status(level, self.name, f'{self.count} {self.word}; last: '
                      f'{self.last_reason or "no reason given"}', values)
