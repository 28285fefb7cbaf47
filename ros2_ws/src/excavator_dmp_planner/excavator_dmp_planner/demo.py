"""Demonstration preprocessing for DMP learning, numpy only.

Recorded excavator motions (e.g. from rosbags) are irregularly sampled, noisy and have
idle time before and after the motion.  preprocess() turns them into a uniformly
sampled, trimmed Demo with smooth velocity and acceleration estimates
(Savitzky-Golay: local polynomial least squares).

The module also holds a synthetic truck-loading motion used by the tests, the
benchmark and the Fig. 5 script.
"""

from dataclasses import dataclass
from functools import lru_cache
import math
from typing import Optional, Sequence, Tuple, Union

import numpy as np

ArrayLike = Union[float, Sequence[float], np.ndarray]


@dataclass
class Demo:
    """A uniformly sampled, trimmed demonstration.

    t: (T,) times [s] starting at 0; pos, vel, acc: (T x n_dims);
    t_start: time of the first kept sample in the input's clock [s].
    """

    t: np.ndarray
    pos: np.ndarray
    vel: np.ndarray
    acc: np.ndarray
    t_start: float = 0.0

    @property
    def duration(self) -> float:
        """Length of the demo [s]."""
        return float(self.t[-1] - self.t[0])

    @property
    def dt(self) -> float:
        """Sample spacing [s]."""
        return float(self.t[1] - self.t[0])


def preprocess(t: ArrayLike, Y: ArrayLike, dt: Optional[float] = None,
               smooth_window_s: float = 0.3, poly_order: int = 3,
               idle_vel_threshold: ArrayLike = 0.05, idle_margin_s: float = 0.1,
               min_motion_s: float = 0.1, min_duration_s: float = 0.5,
               max_drop_fraction: float = 0.05, max_gap_s: float = 0.5,
               trim: bool = True, position_dims: int = 3) -> Demo:
    """Clean a recorded demonstration and return a uniformly sampled Demo.

    1. Rows with a non-finite time or value are dropped if they are at most
       max_drop_fraction of all rows (the gaps are bridged by step 3); more raise.
    2. Samples are sorted by time; samples with equal times are averaged.
    3. Linear interpolation onto a uniform grid of spacing dt (default: the mean of the
       spacings below twice their median, i.e. the nominal rate without gaps).  A gap
       longer than max_gap_s [s] raises ValueError.
    4. Savitzky-Golay smoothing and differentiation: a polynomial of poly_order is
       fitted over smooth_window_s [s] around each sample (edges use the first / last
       full window), giving pos, vel and acc.
    5. Idle trimming (if trim): a sample is moving when the speed of the first
       position_dims dimensions (task space, m/s) or |vel| of any other dimension
       exceeds idle_vel_threshold (scalar, or per dimension: the position group uses
       its smallest entry).  Moving runs shorter than min_motion_s are ignored as noise;
       the motion spans the first to the last remaining moving sample, and
       idle_margin_s [s] of idle time is kept on each side.

    Raises ValueError if the data are malformed, too short, or show no motion.
    """
    t_arr, y_arr = _as_arrays(t, Y)
    t_arr, y_arr = _drop_nonfinite(t_arr, y_arr, max_drop_fraction)
    t_arr, y_arr = _sort_dedupe(t_arr, y_arr)
    step = _grid_spacing(t_arr, dt)
    _check_gaps(t_arr, max_gap_s)
    grid, y_uniform = _resample(t_arr, y_arr, step)
    window = _window_length(smooth_window_s, step, poly_order)
    if y_uniform.shape[0] < window:
        raise ValueError(f'demo too short: {y_uniform.shape[0]} samples '
                         f'({grid[-1] - grid[0]:.3f} s) but the smoothing window needs '
                         f'{window} samples ({smooth_window_s} s).')
    pos, vel, acc = savgol_derivatives(y_uniform, step, window, poly_order)
    first, last = 0, pos.shape[0] - 1
    if trim:
        first, last = _motion_span(vel, step, idle_vel_threshold, idle_margin_s,
                                   min_motion_s, position_dims)
    duration = (last - first) * step
    if duration < min_duration_s:
        raise ValueError(f'demo too short after trimming idle time: {duration:.3f} s, '
                         f'need at least min_duration_s = {min_duration_s} s.')
    keep = slice(first, last + 1)
    return Demo(step * np.arange(last - first + 1), pos[keep].copy(), vel[keep].copy(),
                acc[keep].copy(), float(grid[first]))


def _as_arrays(t: ArrayLike, Y: ArrayLike) -> Tuple[np.ndarray, np.ndarray]:
    """Return t as (T,) and Y as (T x d) float arrays, or raise ValueError."""
    try:
        t_arr = np.asarray(t, dtype=float)
        y_arr = np.asarray(Y, dtype=float)
    except (TypeError, ValueError):
        raise ValueError('t and Y must be numeric arrays.') from None
    if t_arr.ndim != 1:
        raise ValueError(f't must be a 1-D array of times [s], got shape {t_arr.shape}.')
    if y_arr.ndim == 1:
        y_arr = y_arr[:, None]
    if y_arr.ndim != 2 or y_arr.shape[0] != t_arr.shape[0]:
        raise ValueError(f'Y must have shape (len(t), n_dims) = ({t_arr.shape[0]}, n); '
                         f'got {y_arr.shape}.')
    return t_arr, y_arr


def _drop_nonfinite(t: np.ndarray, y: np.ndarray,
                    max_fraction: float) -> Tuple[np.ndarray, np.ndarray]:
    """Drop rows with NaN/inf if they are few, else raise naming how many."""
    bad = ~np.isfinite(t) | ~np.all(np.isfinite(y), axis=1)
    count = int(bad.sum())
    if count > max_fraction * t.shape[0]:
        raise ValueError(f'{count} of {t.shape[0]} samples contain NaN or inf, more than '
                         f'max_drop_fraction = {max_fraction:g}; clean the recording.')
    return (t[~bad], y[~bad]) if count else (t, y)


def _sort_dedupe(t: np.ndarray, y: np.ndarray) -> Tuple[np.ndarray, np.ndarray]:
    """Sort by time and average samples that share a timestamp."""
    if t.shape[0] >= 2 and np.all(np.diff(t) > 0.0):
        return t, y
    order = np.argsort(t, kind='stable')
    t, y = t[order], y[order]
    unique, inverse, counts = np.unique(t, return_inverse=True, return_counts=True)
    if unique.shape[0] == t.shape[0]:
        return t, y
    sums = np.zeros((unique.shape[0], y.shape[1]))
    np.add.at(sums, inverse, y)
    return unique, sums / counts[:, None]


def _grid_spacing(t: np.ndarray, dt: Optional[float]) -> float:
    """Spacing of the uniform grid: dt, or the recording's nominal spacing.

    The nominal spacing is the mean of the spacings below twice the median: with timing
    jitter the median alone is off by ~1 %, and the cut keeps dropped samples out.
    """
    if t.shape[0] < 3:
        raise ValueError(f'demo too short: {t.shape[0]} valid samples, need at least 3.')
    if dt is None:
        steps = np.diff(t)
        mean = (t[-1] - t[0]) / (t.shape[0] - 1)
        if steps.max() - steps.min() <= 1e-9 * mean:
            return float(mean)
        return float(steps[steps < 2.0 * np.median(steps)].mean())
    step = float(dt)
    if not math.isfinite(step) or step <= 0.0:
        raise ValueError(f'dt must be a finite number > 0 [s], got {dt!r}.')
    return step


def _check_gaps(t: np.ndarray, max_gap_s: float) -> None:
    """Raise if the recording has a hole that interpolation should not bridge."""
    steps = np.diff(t)
    worst = int(np.argmax(steps))
    if steps[worst] > max_gap_s:
        raise ValueError(f'recording has a gap of {steps[worst]:.3f} s after '
                         f't = {t[worst]:.3f} s (max_gap_s = {max_gap_s} s).')


def _resample(t: np.ndarray, y: np.ndarray, step: float) -> Tuple[np.ndarray, np.ndarray]:
    """Linear interpolation onto t[0] + k step."""
    count = int(math.floor((t[-1] - t[0]) / step + 1e-9)) + 1
    grid = t[0] + step * np.arange(count)
    if grid.shape[0] == t.shape[0] and np.abs(grid - t).max() <= 1e-9 * step:
        return grid, y
    out = np.empty((count, y.shape[1]))
    for d in range(y.shape[1]):
        out[:, d] = np.interp(grid, t, y[:, d])
    return grid, out


def _window_length(window_s: float, step: float, order: int) -> int:
    """Odd window length in samples covering window_s, long enough for order."""
    if not math.isfinite(window_s) or window_s <= 0.0:
        raise ValueError(f'smooth_window_s must be a finite number > 0 [s], got {window_s!r}.')
    if order < 2:
        raise ValueError(f'poly_order must be >= 2 to estimate accelerations, got {order}.')
    half = max(int(round(window_s / (2.0 * step))), (order + 2) // 2)
    return 2 * half + 1


def savgol_derivatives(y: np.ndarray, step: float, window: int,
                       order: int) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Savitzky-Golay estimates (value, first, second derivative) of y (T x d).

    Interior samples use the centred window; the first and last half-windows evaluate the
    polynomial fitted to the first / last full window, so no padding is invented.
    """
    half = window // 2
    count = y.shape[0]
    evaluation = _savgol_matrices(window, order, step)
    out = np.empty((3,) + y.shape)
    out[:, half:count - half] = _centred_filters(y, window, order, step)
    out[:, :half] = evaluation[:, :half] @ y[:window]
    out[:, count - half:] = evaluation[:, half + 1:] @ y[-window:]
    return out[0], out[1], out[2]


_BLOCK = 16


def _centred_filters(y: np.ndarray, window: int, order: int, step: float) -> np.ndarray:
    """Apply the three centred filters to y (T x d), giving (3, T - W + 1, d).

    Blocks of _BLOCK outputs are one matrix product with a banded Toeplitz matrix over a
    strided view of y: several times faster than copying every overlapping window.
    """
    count, n_dims = y.shape
    n_out = count - window + 1
    n_blocks = -(-n_out // _BLOCK)
    pad = n_blocks * _BLOCK + window - 1 - count
    padded = np.concatenate([y, np.zeros((pad, n_dims))]) if pad else np.ascontiguousarray(y)
    rows, cols = padded.strides
    segments = np.lib.stride_tricks.as_strided(
        padded, shape=(n_blocks, _BLOCK + window - 1, n_dims),
        strides=(_BLOCK * rows, rows, cols), writeable=False)
    out = _toeplitz(window, order, step) @ segments            # (blocks, 3 B, d)
    out = out.reshape(n_blocks, 3, _BLOCK, n_dims).transpose(1, 0, 2, 3)
    return out.reshape(3, n_blocks * _BLOCK, n_dims)[:, :n_out]


@lru_cache(maxsize=16)
def _toeplitz(window: int, order: int, step: float) -> np.ndarray:
    """(3 B, B + W - 1): row k B + b applies centred filter k to output b of a block."""
    centre = _savgol_matrices(window, order, step)[:, window // 2]
    matrix = np.zeros((3, _BLOCK, _BLOCK + window - 1))
    for b in range(_BLOCK):
        matrix[:, b, b:b + window] = centre
    matrix = matrix.reshape(3 * _BLOCK, -1)
    matrix.setflags(write=False)
    return matrix


@lru_cache(maxsize=16)
def _savgol_matrices(window: int, order: int, step: float) -> np.ndarray:
    """(3, W, W): row i of [k] maps a window to the k-th derivative at its sample i."""
    half = window // 2
    offsets = np.arange(-half, half + 1, dtype=float)
    fit = np.linalg.pinv(offsets[:, None] ** np.arange(order + 1))   # (order+1, W)
    result = np.empty((3, window, window))
    for k in range(3):
        basis = np.zeros((window, order + 1))
        for j in range(k, order + 1):
            basis[:, j] = math.factorial(j) / math.factorial(j - k) * offsets ** (j - k)
        result[k] = basis @ fit / step ** k
    result.setflags(write=False)
    return result


def _motion_span(vel: np.ndarray, step: float, threshold: ArrayLike, margin_s: float,
                 min_motion_s: float, position_dims: int) -> Tuple[int, int]:
    """Return indices (first, last) of the motion with the idle margin kept."""
    n_dims = vel.shape[1]
    thr = np.broadcast_to(np.asarray(threshold, dtype=float), (n_dims,))
    if not np.all(np.isfinite(thr)) or np.any(thr <= 0.0):
        raise ValueError(f'idle_vel_threshold must be > 0, got {threshold!r}.')
    group = min(position_dims, n_dims)
    speed = np.linalg.norm(vel[:, :group], axis=1)
    moving = speed > thr[:group].min()
    if group < n_dims:
        moving |= np.any(np.abs(vel[:, group:]) > thr[group:], axis=1)
    moving = _drop_short_runs(moving, max(1, int(round(min_motion_s / step))))
    if not moving.any():
        raise ValueError(f'no motion found: peak task-space speed {speed.max():.4f} '
                         f'is below idle_vel_threshold {thr[:group].min():g}.')
    hits = np.flatnonzero(moving)
    margin = int(round(margin_s / step))
    return max(0, int(hits[0]) - margin), min(vel.shape[0] - 1, int(hits[-1]) + margin)


def _drop_short_runs(mask: np.ndarray, min_length: int) -> np.ndarray:
    """Clear runs of True shorter than min_length samples."""
    edges = np.diff(np.concatenate([[0], mask.astype(np.int8), [0]]))
    starts, stops = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)
    result = np.zeros_like(mask)
    for start, stop in zip(starts, stops):
        if stop - start >= min_length:
            result[start:stop] = True
    return result


# ---------------------------------------------------------------------- synthetic data
LOADING_START = (6.0, 0.0, 2.0, 2.6)
LOADING_GOAL = (1.0, 6.0, 4.5, 1.0)


def _min_jerk(u: np.ndarray) -> np.ndarray:
    """10u^3 - 15u^4 + 6u^5 on [0, 1]."""
    return u ** 3 * (10.0 + u * (-15.0 + 6.0 * u))


def loading_motion(t: ArrayLike, duration: float = 4.0,
                   start: Sequence[float] = LOADING_START,
                   goal: Sequence[float] = LOADING_GOAL) -> np.ndarray:
    """Synthetic truck-loading motion (T x 4: x, y, z [m], q [rad]) for t in [0, duration].

    The bucket swings about the machine's vertical axis from start to goal (polar
    interpolation, pulled in by 0.4 m mid-swing), lifts early in the swing to clear the
    truck's side wall (z above the min-jerk profile, never above the goal), and the
    bucket angle q moves only in the second half.  Velocity and acceleration are zero
    at both ends; outside [0, duration] the machine is at rest.
    """
    u = np.clip(np.asarray(t, dtype=float) / duration, 0.0, 1.0)
    start_a, goal_a = np.asarray(start, dtype=float), np.asarray(goal, dtype=float)
    mj = _min_jerk(u)
    bump = 64.0 * u ** 3 * (1.0 - u) ** 3
    # u^3 (1 - u)^5 peaks at u = 3/8: the lift comes early in the swing.
    lift = u ** 3 * (1.0 - u) ** 5 / (0.375 ** 3 * 0.625 ** 5)
    r0, r1 = np.hypot(start_a[0], start_a[1]), np.hypot(goal_a[0], goal_a[1])
    th0, th1 = np.arctan2(start_a[1], start_a[0]), np.arctan2(goal_a[1], goal_a[0])
    radius = r0 + (r1 - r0) * mj - 0.4 * bump
    theta = th0 + (th1 - th0) * mj
    z = start_a[2] + (goal_a[2] - start_a[2]) * mj + 0.6 * lift
    q = start_a[3] + (goal_a[3] - start_a[3]) * _min_jerk(np.clip(2.0 * u - 1.0, 0.0, 1.0))
    return np.stack([radius * np.cos(theta), radius * np.sin(theta), z, q], axis=-1)


def loading_motion_derivatives(t: ArrayLike, duration: float = 4.0,
                               start: Sequence[float] = LOADING_START,
                               goal: Sequence[float] = LOADING_GOAL
                               ) -> Tuple[np.ndarray, np.ndarray]:
    """Velocity and acceleration of loading_motion (central differences, h = 1e-4 s).

    Accurate to ~1e-6 in acceleration, which is 'analytic' for test purposes.
    """
    t = np.asarray(t, dtype=float)
    h = 1e-4
    ahead = loading_motion(t + h, duration, start, goal)
    centre = loading_motion(t, duration, start, goal)
    behind = loading_motion(t - h, duration, start, goal)
    return (ahead - behind) / (2.0 * h), (ahead - 2.0 * centre + behind) / h ** 2


def synthetic_loading_demo(duration: float = 4.0, rate_hz: float = 100.0,
                           idle_before: float = 0.0, idle_after: float = 0.0,
                           noise_std: float = 0.0, jitter_s: float = 0.0,
                           start: Sequence[float] = LOADING_START,
                           goal: Sequence[float] = LOADING_GOAL,
                           seed: int = 0) -> Tuple[np.ndarray, np.ndarray]:
    """Return the loading motion sampled like a recorder would: (t (T,), Y (T x 4)).

    The motion starts at t = idle_before.  jitter_s adds uniform timing jitter of
    +-jitter_s to every timestamp; noise_std adds Gaussian noise to every value
    (m for x, y, z and rad for q).
    """
    rng = np.random.default_rng(seed)
    total = idle_before + duration + idle_after
    t = np.arange(int(round(total * rate_hz)) + 1) / rate_hz
    if jitter_s > 0.0:
        t = t + rng.uniform(-jitter_s, jitter_s, t.shape)
    y = loading_motion(t - idle_before, duration, start, goal)
    if noise_std > 0.0:
        y = y + rng.normal(0.0, noise_std, y.shape)
    return t, y
