"""Time-optimal timing of a given path: TOPP-RA (Pham and Pham 2018), numpy only.

The path is fixed, q(s) for s in [s_0, s_N], sampled on a grid s_0 < s_1 < ... < s_N with its
derivatives q_s = dq/ds and q_ss = d2q/ds2. A timing is s(t); with x = sdot^2 and u = sddot
the joint motion along the path is

    qd  = q_s sdot                    (so |qd_j| <= v_j  <=>  x <= (v_j / q_s,j)^2)
    qdd = q_s u + q_ss x
    tau = M(q) qdd + C(q, qd) qd + g(q) = a u + b x + c,
          a = M q_s,  b = M q_ss + C(q, q_s) q_s,  c = g(q)       (three RNEA calls a point)

so every limit is linear in (u, x) at a grid point: lo <= A u + B x <= hi, one row per joint and
kind (acceleration, effort), and a cap on x (speed). Between grid points u is constant, so
x_{i+1} = x_i + 2 d_i u_i with d_i = s_{i+1} - s_i ("collocation" at the grid points).

TOPP-RA then needs two passes and no search:

* backward: the controllable sets K_i = [0, k_i], the speeds x_i from which the end (x_N = 0,
  at rest) can still be reached within the limits, from k_N = 0 down to k_0;
* forward: from x_0 = 0, at each point the largest u within the limits whose x_{i+1} stays in
  K_{i+1}. This greedy timing is time-optimal for the discretised problem (Pham and Pham 2018,
  Theorem 2), and it never needs to replan or slow anything down as a whole.

With the path at rest feasible everywhere (|c| within the effort limits: the arm can hold each
point against gravity, checked first), 0 belongs to every K_i, and each K_i is an interval whose
upper end is a minimum of closed-form terms: the 2-variable linear programs of TOPP-RA have an
explicit solution here, so each pass is one scalar loop over the grid (about 1 microsecond a
point), not one LP solver call a point as in the toppra package. bench/bench_topp.py compares
the two on the same paths (duration and time).

The result is a TimingResult: the times t_i at the grid points, x_i, u_i, and resample() turns
it into (s, sdot, sddot) at any times (u is constant between grid points, so s(t) is exact
there). Nothing here knows about DMPs, ROS or pinocchio: the planner builds the rows.
"""
from __future__ import annotations

from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

import numpy as np

# |A| below this (relative to the row's own scale) makes a row a bound on x alone.
_FLAT = 1e-12


@dataclass
class Constraints:
    """The limits along a path, at its N + 1 grid points.

    s: (N+1,) the grid [path units]; A, B, lo, hi: (N+1, m) rows lo <= A u + B x <= hi;
    x_cap: (N+1,) the speed caps on x = sdot^2 [path units^2 / s^2]; names: m row names for
    the messages ('boom_joint effort').
    """

    s: np.ndarray
    A: np.ndarray
    B: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    x_cap: np.ndarray
    names: Tuple[str, ...]


@dataclass
class TimingResult:
    """The time-optimal timing on the grid, or why there is none.

    success: False with message when the path cannot be timed within the limits (then the
      arrays are empty). t: (N+1,) [s] at the grid points, from 0; x: sdot^2; u: sddot, (N,)
      constant from point i to i + 1; duration = t[-1] [s].
    """

    success: bool
    message: str
    s: np.ndarray
    t: np.ndarray
    x: np.ndarray
    u: np.ndarray

    @property
    def duration(self) -> float:
        return float(self.t[-1]) if self.success else math.nan


def joint_constraints(s: np.ndarray, q_s: np.ndarray, q_ss: np.ndarray,
                      velocity_limit: Sequence[float], acceleration_limit: Sequence[float],
                      effort: Optional[Tuple[np.ndarray, np.ndarray, np.ndarray]] = None,
                      effort_limit: Optional[Sequence[float]] = None,
                      joint_names: Optional[Sequence[str]] = None,
                      speed_margin: float = 1.0, accel_margin: float = 1.0,
                      effort_margin: float = 1.0,
                      effort_reserve: Optional[Sequence[float]] = None,
                      path_speed: float = math.inf,
                      path_acceleration: float = math.inf) -> Constraints:
    """The rows of a joint path's speed, acceleration and effort limits.

    s (N+1,); q_s, q_ss (N+1, n) [rad per path unit (squared)]; the limits (n,) [rad/s],
    [rad/s^2], [N*m] (inf: none); effort (a, b, c), each (N+1, n) [N*m] with tau = a u +
    b x + c; the margins scale the limits (a share kept for the feedback); effort_reserve
    (n,) [N*m] is taken off the effort limits first (e.g. the most the joint damping can
    take at full speed, a term the rows cannot hold: it goes with sdot, not sdot^2);
    path_speed and path_acceleration bound |sdot| and |sddot| themselves [path units / s,
    / s^2] (inf: not).
    """
    s = np.asarray(s, dtype=float)
    q_s = np.atleast_2d(np.asarray(q_s, dtype=float))
    q_ss = np.atleast_2d(np.asarray(q_ss, dtype=float))
    n = q_s.shape[1]
    names = list(joint_names) if joint_names is not None else [f'joint {j}'
                                                               for j in range(n)]
    if s.ndim != 1 or q_s.shape != (len(s), n) or q_ss.shape != q_s.shape:
        raise ValueError(f'joint_constraints needs s (N+1,) and q_s, q_ss (N+1, n), got '
                         f'{s.shape}, {q_s.shape}, {q_ss.shape}')
    v = speed_margin * np.asarray(velocity_limit, dtype=float)
    with np.errstate(divide='ignore', over='ignore'):
        x_cap = np.min(np.where(np.abs(q_s) > 0.0, (v / np.maximum(np.abs(q_s), 1e-300))
                                ** 2, np.inf), axis=1)
    acc = accel_margin * np.asarray(acceleration_limit, dtype=float)
    blocks_A, blocks_B, blocks_lo, blocks_hi, row_names = [], [], [], [], []
    finite = np.isfinite(acc)
    if np.any(finite):
        blocks_A.append(q_s[:, finite])
        blocks_B.append(q_ss[:, finite])
        blocks_lo.append(np.broadcast_to(-acc[finite], q_s[:, finite].shape))
        blocks_hi.append(np.broadcast_to(acc[finite], q_s[:, finite].shape))
        row_names += [f'{names[j]} acceleration' for j in np.flatnonzero(finite)]
    if effort is not None:
        a, b, c = (np.asarray(e, dtype=float) for e in effort)
        limit = np.asarray(effort_limit, dtype=float) * effort_margin
        if effort_reserve is not None:
            limit = limit - np.asarray(effort_reserve, dtype=float)
        blocks_A.append(a)
        blocks_B.append(b)
        blocks_lo.append(-limit - c)
        blocks_hi.append(limit - c)
        row_names += [f'{name} effort' for name in names]
    if math.isfinite(path_speed):
        x_cap = np.minimum(x_cap, path_speed * path_speed)
    if math.isfinite(path_acceleration):
        blocks_A.append(np.ones((len(s), 1)))
        blocks_B.append(np.zeros((len(s), 1)))
        blocks_lo.append(np.full((len(s), 1), -path_acceleration))
        blocks_hi.append(np.full((len(s), 1), path_acceleration))
        row_names.append('path acceleration')
    if not blocks_A:
        shape = (len(s), 0)
        return Constraints(s, np.zeros(shape), np.zeros(shape), np.zeros(shape),
                           np.zeros(shape), x_cap, ())
    return Constraints(s, np.hstack(blocks_A), np.hstack(blocks_B), np.hstack(blocks_lo),
                       np.hstack(blocks_hi), x_cap, tuple(row_names))


@dataclass
class Limits:
    """Other limits for the rows of a Constraints (the same path and rows, e.g. without the
    margins): lo, hi (N+1, m), x_cap (N+1,), and those of its inner points (N, m) if any."""

    lo: np.ndarray
    hi: np.ndarray
    x_cap: np.ndarray
    mid_lo: Optional[np.ndarray] = None
    mid_hi: Optional[np.ndarray] = None
    mid_x_cap: Optional[np.ndarray] = None


def parameterize(c: Constraints, mid: Optional[Constraints] = None) -> TimingResult:
    """The time-optimal timing from rest to rest along the grid of c (TOPP-RA).

    mid: the same rows at one point inside each segment (N points, mid.s[i] in
    (c.s[i], c.s[i + 1]); rows of segments without one: A = B = 0, lo = -inf, hi = inf), held
    too: the limits then hold at three points of each segment, not two.
    """
    return parameterize_each(c, mid, ())[0]


def parameterize_each(c: Constraints, mid: Optional[Constraints],
                      others: Sequence[Limits]) -> List[TimingResult]:
    """parameterize() for c's limits and for each of others' on the same rows, at once (the
    work on the rows is shared; the passes are one scalar loop each)."""
    s = np.asarray(c.s, dtype=float)
    n_pts = len(s)
    empty = np.zeros(0)
    sets = [Limits(c.lo, c.hi, c.x_cap, *((mid.lo, mid.hi, mid.x_cap) if mid is not None
                                          else (None, None, None)))] + list(others)

    def fail(message: str) -> List[TimingResult]:
        return [TimingResult(False, message, s, empty, empty, empty) for _ in sets]

    if n_pts < 2 or not np.all(np.diff(s) > 0.0):
        return fail('the path grid needs at least 2 increasing points')
    if not math.isfinite(float(np.sum(c.A)) + float(np.sum(c.B))):
        return fail('the path or its dynamics are not finite')
    d = np.diff(s)
    # Stage i (0 .. N-1) holds its own rows and, with x_{i+1} = x_i + 2 d_i u_i, those of point
    # i + 1 ("interpolation", toppra's default scheme): A_{i+1} u + B_{i+1} (x + 2 d u) in the
    # limits of i + 1. Point i + 1's rows catch what the collocation at i alone misses where
    # the path starts or ends at rest (q_s = 0 there, so point i's rows do not bound u).
    two_d = 2.0 * d[:, None]
    A = np.hstack((c.A[:-1], c.A[1:] + two_d * c.B[1:]))
    B = np.hstack((c.B[:-1], c.B[1:]))
    if mid is not None:
        # At s_i + f d_i, x = x_i + 2 f d_i u: A_m u + B_m (x + 2 f d u) within the limits.
        two_fd = 2.0 * (np.asarray(mid.s, dtype=float) - s[:-1])[:, None]
        # and the speed cap there: 2 f d u + x <= x_cap.
        A = np.hstack((A, mid.A + two_fd * mid.B, two_fd))
        B = np.hstack((B, mid.B, np.ones_like(two_fd)))
    LO, HI, CAP = [], [], []
    for lim in sets:
        lo, hi = np.asarray(lim.lo, dtype=float), np.asarray(lim.hi, dtype=float)
        if np.isnan(lo).any() or np.isnan(hi).any() or np.isnan(lim.x_cap).any():
            return fail('the limits are not numbers')
        # At rest (x = 0, u = 0) every row must hold: lo <= 0 <= hi (the arm can hold it).
        bad = (lo > 0.0) | (hi < 0.0)
        if np.any(bad):
            i, r = np.argwhere(bad)[0]
            need = -lo[i, r] if lo[i, r] > 0.0 else -hi[i, r]
            return fail(f'the {c.names[r]} limit is exceeded at rest at path point {i} of '
                        f'{n_pts} (holding it needs {abs(need):.4g} beyond the limit)')
        parts_lo, parts_hi = [lo[:-1], lo[1:]], [hi[:-1], hi[1:]]
        if mid is not None:
            if np.any((lim.mid_lo > 0.0) | (lim.mid_hi < 0.0)):
                i, r = np.argwhere((lim.mid_lo > 0.0) | (lim.mid_hi < 0.0))[0]
                return fail(f'the {c.names[r]} limit is exceeded at rest between path points '
                            f'{i} and {i + 1} of {n_pts}')
            parts_lo += [lim.mid_lo, np.full((n_pts - 1, 1), -np.inf)]
            parts_hi += [lim.mid_hi, np.asarray(lim.mid_x_cap, dtype=float)[:, None]]
        LO.append(np.hstack(parts_lo))
        HI.append(np.hstack(parts_hi))
        CAP.append(np.asarray(lim.x_cap, dtype=float)[:-1])
    K = len(sets)
    lo, hi = np.concatenate(LO), np.concatenate(HI)     # (K N, M): the sets one after another
    scale = np.maximum(np.abs(A), 1.0) * _FLAT
    flat = np.abs(A) <= scale
    A_safe = np.where(flat, 1.0, A)
    pos = np.tile(A_safe > 0.0, (K, 1))
    inv = np.tile(1.0 / A_safe, (K, 1))
    # u >= alpha x + beta_lo and u <= alpha x + beta_hi, for the rows with A != 0.
    alpha = np.tile(-B / A_safe, (K, 1))
    beta_lo = np.where(pos, lo, hi) * inv
    beta_hi = np.where(pos, hi, lo) * inv
    flat_k, B_k = np.tile(flat, (K, 1)), np.tile(B, (K, 1))
    # Rows with A = 0 bound x alone: lo <= B x <= hi (with x >= 0 only the upper ends count).
    with np.errstate(divide='ignore', invalid='ignore'):
        x_flat = np.where(flat_k & (B_k > 0.0), hi / B_k,
                          np.where(flat_k & (B_k < 0.0), lo / B_k, np.inf))
    x_max = np.minimum(np.concatenate(CAP), np.min(x_flat, axis=1, initial=np.inf))
    # The maximum velocity curve: the largest x at which the lower lines of u all stay under
    # the upper ones, max_j (alpha_j x + beta_lo_j) <= min_k (alpha_k x + beta_hi_k). Their
    # difference f is convex and <= 0 at x = 0, so Newton's steps on its active pieces, from
    # the caps down, land on its root exactly within a few steps (each step's tangent is under
    # f, so it never passes the root).
    active = ~flat_k
    al = np.where(active, alpha, 0.0)
    bl = np.where(active, beta_lo, -np.inf)
    bh = np.where(active, beta_hi, np.inf)
    x_max = _mvc(al, bl, bh, np.minimum(x_max, 1e12))
    # From x_i, the largest u must still leave x_{i+1} >= 0: (1 + 2 d alpha) x + 2 d beta_hi >= 0.
    two_dk = np.tile(two_d, (K, 1))
    r = 1.0 + two_dk * alpha
    with np.errstate(divide='ignore', invalid='ignore'):
        down = np.where(active & (r < 0.0), two_dk * beta_hi / -r, np.inf)
    cap = np.minimum(x_max, np.min(down, axis=1, initial=np.inf))
    # Backward pass: k_i = min(cap_i, min_j (k_{i+1} - 2 d beta_lo_j) / (1 + 2 d alpha_j)) over
    # the rows with 1 + 2 d alpha_j > 0 (the others hold for every x >= 0 when 0 is feasible);
    # as k w_j - p_j with w = 1 / r (w = 0, p = -inf for the rows that do not count). Only the
    # rows that can be the least for some k in [0, cap_{i+1}] are kept for the scalar loop.
    use = active & (r > 0.0)
    w = np.where(use, 1.0 / np.where(use, r, 1.0), 0.0)
    pw = np.where(use, two_dk * np.where(use, beta_lo, 0.0) * w, -np.inf)
    n = n_pts - 1
    k_hi = np.concatenate([np.append(cap[q * n + 1:(q + 1) * n], 0.0) for q in range(K)])
    W, PW, off = _envelope(w, pw, k_hi, cap)
    caps = cap.tolist()
    ks = []
    for q in range(K):
        k = [0.0] * n_pts
        nxt = 0.0                      # k_N: the end at rest
        for i in range(n - 1, -1, -1):
            best = caps[q * n + i]
            for j in range(off[q * n + i], off[q * n + i + 1]):
                v = nxt * W[j] - PW[j]
                if v < best:
                    best = v
            if best < 0.0:
                best = 0.0
            k[i] = best
            nxt = best
        ks.append(k)
    # Forward pass: the largest u, kept inside K_{i+1}: u <= alpha_j x + beta_hi_j and
    # u <= (k_{i+1} - x) / (2 d), for x in [0, k_i] (the same pruning).
    k_arr = np.array(ks)                                   # (K, N + 1)
    ua = np.hstack((np.where(active, alpha, 0.0), -1.0 / two_dk))
    ub = np.hstack((np.where(active, beta_hi, np.inf), k_arr[:, 1:].reshape(-1, 1) / two_dk))
    UA, UB, uoff = _envelope(ua, -ub, k_arr[:, :-1].ravel(), np.full(K * n, np.inf))
    dl = d.tolist()
    out = []
    for q in range(K):
        x = [0.0] * n_pts
        u = [0.0] * n
        xi = 0.0
        for i in range(n):
            top = math.inf
            for j in range(uoff[q * n + i], uoff[q * n + i + 1]):
                v = UA[j] * xi - UB[j]
                if v < top:
                    top = v
            u[i] = top
            xi = xi + 2.0 * dl[i] * top
            if xi < 0.0:
                xi = 0.0
            x[i + 1] = xi
        x_arr = np.array(x)
        x_arr[-1] = 0.0
        sd = np.sqrt(x_arr)
        speed = sd[:-1] + sd[1:]
        if np.any(speed <= 0.0):
            i = int(np.argmax(speed <= 0.0))
            out.append(TimingResult(False, f'the path cannot move at path point {i} of '
                                    f'{n_pts}: its limits allow no speed there', s, empty,
                                    empty, empty))
            continue
        u_arr = (x_arr[1:] - x_arr[:-1]) / (2.0 * d)   # exact for the clipped x
        t = np.concatenate(([0.0], np.cumsum(2.0 * d / speed)))
        out.append(TimingResult(True, f'timed {n_pts} path points: {t[-1]:.3f} s', s, t, x_arr,
                                u_arr))
    return out


def _mvc(al: np.ndarray, bl: np.ndarray, bh: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The largest x <= the given x of each stage where max_j (al_j x + bl_j) <= min_k (al_k x
    + bh_k) (rows of al, bl, bh; bl = -inf, bh = inf for rows that do not count)."""
    rows = np.arange(al.shape[0])
    for _ in range(64):
        lower = al * x[:, None] + bl
        upper = al * x[:, None] + bh
        j = np.argmax(lower, axis=1)
        k = np.argmin(upper, axis=1)
        gap = lower[rows, j] - upper[rows, k]
        over = gap > 1e-12 * np.maximum(1.0, np.abs(upper[rows, k]))
        if not np.any(over):
            break
        slope = al[rows, j] - al[rows, k]
        with np.errstate(divide='ignore', invalid='ignore'):
            step = np.where(over & (slope > 0.0), gap / slope, np.where(over, x, 0.0))
        x = np.maximum(x - step, 0.0)
    return x


def _envelope(w: np.ndarray, p: np.ndarray, hi: np.ndarray, cap: np.ndarray):
    """The lines y = w_j k - p_j of each stage (rows of w, p; p = -inf: no line) that can be the
    least one for some k in [0, hi], and below cap there; flattened: (w, p, offsets) as lists,
    stage i's lines at offsets[i]:offsets[i + 1].

    Exact and cheap: with A the least line at k = 0 and B the least at hi, the least of all
    lines is the least of A, B and the lines that are below min(A, B) at its peak k* (a line
    below that tent somewhere is below it at k*, since the tent minus a line is linear on each
    side of k* and not positive at both ends)."""
    hi = np.minimum(hi, 1e12)
    rows = np.arange(w.shape[0])
    with np.errstate(invalid='ignore', over='ignore'):
        y0 = -p
        y1 = w * hi[:, None] - p
        a = np.argmin(y0, axis=1)
        b = np.argmin(y1, axis=1)
        wa, pa, wb, pb = w[rows, a], p[rows, a], w[rows, b], p[rows, b]
        dw = wa - wb
        ks = np.clip(np.where(dw != 0.0, (pa - pb) / np.where(dw != 0.0, dw, 1.0), 0.0),
                     0.0, hi)
        ks = np.where(np.isfinite(ks), ks, 0.0)
        tent = np.minimum(wa * ks - pa, wb * ks - pb)
        keep = (w * ks[:, None] - p) < tent[:, None]
        keep[rows, a] = True
        keep[rows, b] = True
        keep &= np.isfinite(y0) & ~((y0 >= cap[:, None]) & (y1 >= cap[:, None]))
    counts = np.count_nonzero(keep, axis=1)
    offsets = np.concatenate(([0], np.cumsum(counts))).tolist()
    return w[keep].tolist(), p[keep].tolist(), offsets


def resample(timing: TimingResult,
             times: np.ndarray) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, sdot, sddot) of the timing at the given times [s] (clipped to [0, duration]).

    u is constant between grid points, so within a segment s = s_i + sdot_i dt + u_i dt^2 / 2
    exactly; at a grid point sddot is the next segment's u.
    """
    if not timing.success:
        raise ValueError(f'cannot resample a failed timing: {timing.message}')
    t = timing.t
    times = np.clip(np.asarray(times, dtype=float), 0.0, t[-1])
    i = np.clip(np.searchsorted(t, times, side='right') - 1, 0, len(t) - 2)
    h = times - t[i]
    sd0 = np.sqrt(timing.x[i])
    ui = timing.u[i]
    s = timing.s[i] + sd0 * h + 0.5 * ui * h * h
    sdot = np.maximum(sd0 + ui * h, 0.0)
    return np.minimum(s, timing.s[-1]), sdot, ui


def smooth(timing: TimingResult, times: np.ndarray,
           window: float) -> Tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(s, sdot, sddot) at the given times [s] of the timing averaged over a moving window
    [s]: s~(t) = (1 / W) integral of s over [t - W, t], exactly (u is constant between grid
    points, so the integral is a cubic there). It lasts duration + W.

    TOPP-RA's timing is bang-bang: its sddot jumps where a limit changes over, which samples
    a controller interpolates cannot follow (a quintic between two samples across a jump
    overshoots it). Averaged, sddot~ = (sdot(t) - sdot(t - W)) / W is continuous: each jump
    becomes a ramp W long. The efforts are then about the window's average of the timing's
    efforts, within the same limits up to how much the path's dynamics change over W.
    """
    if not timing.success:
        raise ValueError(f'cannot smooth a failed timing: {timing.message}')
    if not (math.isfinite(window) and window > 0.0):
        raise ValueError(f'window must be > 0 [s], got {window}')
    t, x, u, sg = timing.t, timing.x, timing.u, timing.s
    sd = np.sqrt(x)
    h = np.diff(t)
    # The integral of s from 0 to each grid time.
    seg = (sg[:-1] - sg[0]) * h + 0.5 * sd[:-1] * h * h + u * h ** 3 / 6.0
    cum = np.concatenate(([0.0], np.cumsum(seg)))
    T, s_end = t[-1], sg[-1] - sg[0]

    def integral(at: np.ndarray) -> np.ndarray:
        a = np.clip(at, 0.0, T)
        i = np.clip(np.searchsorted(t, a, side='right') - 1, 0, len(t) - 2)
        d = a - t[i]
        inside = cum[i] + (sg[i] - sg[0]) * d + 0.5 * sd[i] * d * d + u[i] * d ** 3 / 6.0
        return inside + s_end * np.maximum(at - T, 0.0)

    times = np.asarray(times, dtype=float)
    s_now, sd_now, _ = resample(timing, times)
    s_then, sd_then, _ = resample(timing, times - window)
    s_now = np.where(times > T, sg[-1], s_now)
    s_then = np.where(times - window < 0.0, sg[0], s_then)
    sd_now = np.where(times > T, 0.0, sd_now)
    sd_then = np.where(times - window < 0.0, 0.0, sd_then)
    s_avg = sg[0] + (integral(times) - integral(times - window)) / window
    return (np.clip(s_avg, sg[0], sg[-1]), (s_now - s_then) / window,
            (sd_now - sd_then) / window)
