"""Bending a DMP's path around what it would hit (no rclpy).

A plan is checked against the truck and the perceived obstacles with the machine's whole
geometry (excavator_description.collision). Where it comes closer than the clearance it must
keep, the path is bent: a smooth offset is added over the stretch that is too close, ramping in
before it and out after it, so that the start and the goal are kept. The offset is a lift (up,
over a wall, a cab or a low object), a curl of the bucket (its pitch q up: a curled bucket
hangs less far below its pivot, so it passes over a cab that a lift would take out of reach,
as an operator crosses a close truck's cab with the bucket curled), or a shift of the pivot
along the line from the swing axis (in or out, around a pole). Adding an offset d(t) to the
DMP's output is the same as giving its transformation system the coupling term
tau^2 d'' + D tau d' + K d (Pastor 2009's C_t): a coupling that is known over the whole path,
so that the bent plan is one plan, checked and timed like any other. The bends are tried
lifts, curls, shifts, each smallest first, and the first that keeps the clearance is taken; if
none does, the plan is refused with the obstacle and the distance.
"""
from dataclasses import dataclass, replace
import math
from typing import Callable, List, Optional, Tuple

import numpy as np

from .dmp import Plan


@dataclass
class AvoidConfig:
    """How plans keep clear. Units: m, s (of the path's own timing)."""

    clearance: float = 0.15          # [m] least distance between the machine's cover (which is
    # itself up to 0.08 m larger than the machine) and the truck or an obstacle, along the plan
    ramp: float = 0.8                # [s] of the DMP's timing: each ramp of a bend
    lifts: Tuple[float, ...] = (0.25, 0.5, 0.75, 1.0, 1.5)          # [m] up
    shifts: Tuple[float, ...] = (-0.5, 0.5, -1.0, 1.0, -1.5, 1.5)   # [m] out (+) or in (-)
    curls: Tuple[float, ...] = (0.3, 0.6, 0.9)                      # [rad] bucket curled more
    # A path that leaves the reach inside (not at its start or goal) is bent back into it:
    # out from the swing axis, or down (a close truck's path can pass the boom's raise limit).
    reach_bends: Tuple[Tuple[str, float], ...] = (
        ('shift', 0.25), ('lift', -0.25), ('shift', 0.5), ('lift', -0.5), ('shift', 0.75),
        ('lift', -0.75))
    refine: int = 4                  # a segment whose bound is too low is checked at this many
    # points (the samples are then 4x as dense there; the bound between them 4x as tight)


def _smoothstep(u: np.ndarray):
    """The quintic smoothstep of u clipped to [0, 1], and its first two derivatives in u."""
    u = np.clip(u, 0.0, 1.0)
    return (u ** 3 * (10.0 - 15.0 * u + 6.0 * u * u), 30.0 * u * u * (1.0 - u) ** 2,
            60.0 * u * (1.0 - u) * (1.0 - 2.0 * u))


def window(t: np.ndarray, ta: float, tb: float, ramp: float):
    """A smooth window over the times t: 0 before ta - ramp and after tb + ramp, 1 from ta to
    tb, quintic smoothsteps between (continuous to the second derivative). Returns w, dw/dt,
    d2w/dt2."""
    s1, d1, dd1 = _smoothstep((t - (ta - ramp)) / ramp)
    s2, d2, dd2 = _smoothstep(((tb + ramp) - t) / ramp)
    rising = t <= 0.5 * (ta + tb)
    return (np.where(rising, s1, s2), np.where(rising, d1, -d2) / ramp,
            np.where(rising, dd1, dd2) / (ramp * ramp))


def bend(path: Plan, kind: str, amount: float, ta: float, tb: float, ramp: float) -> Plan:
    """The path with an offset of `amount` [m] over [ta, tb] (ramped over `ramp` [s] each side):
    kind 'lift' (z), 'curl' (the bucket's pitch q, [rad], + curled) or 'shift' (x, y along the
    line from the swing axis, + outward)."""
    w, dw, ddw = window(path.t, ta, tb, ramp)
    pos, vel, acc = path.pos.copy(), path.vel.copy(), path.acc.copy()
    if kind == 'lift':
        pos[:, 2] += amount * w
        vel[:, 2] += amount * dw
        acc[:, 2] += amount * ddw
    elif kind == 'curl':
        pos[:, 3] += amount * w
        vel[:, 3] += amount * dw
        acc[:, 3] += amount * ddw
    elif kind == 'shift':
        # u: the unit vector from the axis; its rates from the path's own (u' = theta' n).
        x, y = path.pos[:, 0], path.pos[:, 1]
        r2 = np.maximum(x * x + y * y, 1e-9)
        r = np.sqrt(r2)
        u = np.column_stack([x / r, y / r])
        nrm = np.column_stack([-u[:, 1], u[:, 0]])
        vx, vy = path.vel[:, 0], path.vel[:, 1]
        ax, ay = path.acc[:, 0], path.acc[:, 1]
        th_d = (x * vy - y * vx) / r2
        r_d = (x * vx + y * vy) / r
        th_dd = (x * ay - y * ax) / r2 - 2.0 * r_d * th_d / r
        du = th_d[:, None] * nrm
        ddu = th_dd[:, None] * nrm - (th_d * th_d)[:, None] * u
        d = amount * w
        dd = amount * dw
        ddd = amount * ddw
        pos[:, :2] += d[:, None] * u
        vel[:, :2] += dd[:, None] * u + d[:, None] * du
        acc[:, :2] += ddd[:, None] * u + 2.0 * dd[:, None] * du + d[:, None] * ddu
    else:
        raise ValueError(f"kind must be 'lift', 'curl' or 'shift', got {kind!r}")
    return replace(path, pos=pos, vel=vel, acc=acc)


def hermite_between(path: Plan, j: int, k: int) -> np.ndarray:
    """k task-space points strictly inside the segment from sample j to j + 1 (cubic Hermite on
    the samples' positions and rates)."""
    h = float(path.t[j + 1] - path.t[j])
    r = (np.arange(1, k + 1) / (k + 1))[:, None]
    p0, p1 = path.pos[j], path.pos[j + 1]
    m0, m1 = path.vel[j] * h, path.vel[j + 1] * h
    r2, r3 = r * r, r * r * r
    return (2 * r3 - 3 * r2 + 1) * p0 + (r3 - 2 * r2 + r) * m0 + (-2 * r3 + 3 * r2) * p1 \
        + (r3 - r2) * m1


@dataclass
class Verdict:
    """The outcome of keeping a path clear."""

    path: Optional[Plan]             # the path to use (bent or as it was); None: refused
    joints: Optional[np.ndarray]     # its IK
    clearance: float                 # [m] its least clearance (inf: nothing near)
    obstacle: str                    # the nearest obstacle's name
    body: str                        # the machine's nearest body
    bend: str                        # '' (not bent), or what was done: 'lift 0.50 m', ...
    message: str


Check = Callable[[np.ndarray, bool], object]       # joints (N, 4), between -> Clearance
Solve = Callable[[np.ndarray, np.ndarray], Optional[np.ndarray]]   # task (N, 4), seed -> joints


def into_reach(path: Plan, bad: np.ndarray, solve: Solve, seed: np.ndarray,
               cfg: AvoidConfig) -> Tuple[Optional[Plan], Optional[np.ndarray], str]:
    """A path whose points `bad` (a mask) are out of reach, bent back into it over their
    stretch (cfg.reach_bends, in order): (the bent path, its joints, what was done), or
    (None, None, why not). The start and the goal are kept, so they must be reachable."""
    idx = np.flatnonzero(bad)
    t = path.t
    if idx.size == 0:
        return path, None, ''
    if idx[0] == 0 or idx[-1] == len(t) - 1:
        return None, None, 'its start or goal is out of reach, and a bend keeps them'
    ta, tb = float(t[idx[0]]), float(t[idx[-1]])
    # The ramps grow with the path (a path slowed down for the joint speeds gets a bend no
    # faster than the rest of it), within the room before and after the stretch.
    ramp = min(max(cfg.ramp, 0.15 * float(t[-1] - t[0])), max(ta - t[0], 1e-3),
               max(t[-1] - tb, 1e-3))
    tried = []
    for kind, amount in cfg.reach_bends:
        bent = bend(path, kind, amount, ta, tb, ramp)
        q = solve(bent.pos, seed)
        label = f'{kind} {amount:+.2f} m'
        if q is not None:
            return bent, q, f'{label} from t = {ta:.2f} to {tb:.2f} s, into reach'
        tried.append(label)
    return None, None, 'bends tried: ' + ', '.join(tried) + ': each still out of reach'


def path_clearance(path: Plan, joints: np.ndarray, check: Check, solve: Solve,
                   cfg: AvoidConfig):
    """The least clearance of a path: at its samples, and between them by the bound; where the
    bound is below the clearance but both samples are not, the segment is checked at cfg.refine
    points inside it and bounded again. Returns (distance, the Clearance of the worst part,
    the whole path's Clearance with the bound)."""
    full = check(joints, True)
    if full.distance >= cfg.clearance or not math.isfinite(full.distance):
        return full.distance, full, full
    at = check(joints, False)
    if at.distance < cfg.clearance:
        return full.distance, full, full     # a sample itself is too close
    seg = np.flatnonzero(full.per_sample[:-1] < cfg.clearance)
    worst = at
    for j in seg:
        inner = hermite_between(path, int(j), cfg.refine)
        q = solve(inner, joints[j])
        if q is None:
            return -math.inf, full, full
        part = check(np.vstack([joints[j], q, joints[j + 1]]), True)
        if part.distance < worst.distance:
            worst = part
    return worst.distance, worst, full


def keep_clear(path: Plan, joints: np.ndarray, check: Check, solve: Solve,
               cfg: AvoidConfig, name: str) -> Verdict:
    """The path as it is if it keeps cfg.clearance, else the first bend that does, else a
    refusal naming the nearest obstacle and its distance."""
    dist, worst, first = path_clearance(path, joints, check, solve, cfg)
    if dist >= cfg.clearance:
        return Verdict(path, joints, dist, worst.obstacle, worst.body, '',
                       'clear' if not math.isfinite(dist) else
                       f'{dist:.2f} m from {worst.obstacle} at the least')
    low = np.flatnonzero(first.per_sample < cfg.clearance)
    t = path.t
    ta, tb = float(t[low[0]]), float(t[min(low[-1] + 1, len(t) - 1)])
    span = f'{first.body} {first.distance:.2f} m from {first.obstacle} at t = ' \
        f'{t[first.index]:.2f} s of {name}'
    for end, i in (('start', 0), ('goal', len(t) - 1)):
        if first.per_sample[i] < cfg.clearance:
            # A bend keeps the start and the goal: it cannot help there.
            here = check(joints[i:i + 1], False)
            what = (f'{here.obstacle} is {here.distance:.2f} m from the {here.body} at the '
                    f'{end}')
            if here.body == 'base_link':
                advice = "it stands on the machine's undercarriage: is it real?"
            elif i == 0:
                advice = 'and a bend keeps the start: move the arm away first.'
            else:
                advice = 'and a bend keeps the goal: choose another goal.'
            return Verdict(None, None, here.distance, here.obstacle, here.body, '',
                           f'{span}; {what} (clearance {cfg.clearance:.2f} m), {advice}')
    ramp = min(cfg.ramp, max(ta - t[0], 1e-3), max(t[-1] - tb, 1e-3))
    tried: List[str] = []
    for kind, amounts in (('lift', cfg.lifts), ('curl', cfg.curls), ('shift', cfg.shifts)):
        for amount in amounts:
            bent = bend(path, kind, amount, ta, tb, ramp)
            q = solve(bent.pos, joints[0])
            label = f'{kind} {amount:+.2f} {"rad" if kind == "curl" else "m"}'
            if q is None:
                tried.append(f'{label}: out of reach')
                continue
            d, w, _ = path_clearance(bent, q, check, solve, cfg)
            if d >= cfg.clearance:
                return Verdict(bent, q, d, w.obstacle, w.body, label,
                               f'{span}; bent ({label} from t = {ta:.2f} to {tb:.2f} s): '
                               f'{d:.2f} m at the least')
            tried.append(f'{label}: {d:.2f} m from {w.obstacle}')
    return Verdict(None, None, first.distance, first.obstacle, first.body, '',
                   f'no plan of {name} keeps {cfg.clearance:.2f} m from {first.obstacle}: the '
                   f'path comes within {first.distance:.2f} m of it ({first.body}, t = '
                   f'{t[first.index]:.2f} s); bends tried: ' + '; '.join(tried) + '.')
