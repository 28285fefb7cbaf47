#!/usr/bin/env python3
"""The planner's TOPP-RA (excavator_dmp_planner.timing) against the toppra package.

    .venv-bench/bin/python bench/bench_topp.py [--paths 50] [--payload 1600]

For random load goals, the planner builds the DMP's joint path (the shipped library's
load_left, sampled every path_dt) and its TOPP-RA grid. Both solvers then time the same path on
the same grid, rest to rest, within the same limits: joint speed and acceleration limits and the
RNEA effort limits with the payload, the planner's margins (0.95, 0.9) and damping reserve.

- ours: the rows from the path's own rates (three RNEA a point, at the grid and one sample
  inside each segment) and timing.parameterize_each, for the plan and for its bound (without
  margins) together, as plan_load does; and the plan alone;
- toppra 0.6.10: SplineInterpolator through the same joint samples, JointVelocityConstraint,
  JointAccelerationConstraint and JointTorqueConstraint (its inv_dyn calls pinocchio's RNEA on
  the same model), TOPPRA with its default seidel solver on the same grid, the plan alone.

It prints the time per path (p50, p99) and the durations (toppra's over ours). Runs in the bench
venv (bench/setup_bench_venv.sh), which has toppra, scipy and pinocchio.
"""
import argparse
import os
from pathlib import Path
import platform
import sys
import time

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
for pkg in ('excavator_description', 'excavator_dmp_planner', 'excavator_bags'):
    sys.path.insert(0, str(ROOT / 'ros2_ws' / 'src' / pkg))

from excavator_dmp_planner.planner import Planner  # noqa: E402, I100
from excavator_dmp_planner.timing import parameterize  # noqa: E402
import pinocchio as pin  # noqa: E402, I100
import toppra  # noqa: E402
import toppra.algorithm  # noqa: E402
import toppra.constraint as tc  # noqa: E402

START = (7.007, 0.0, 2.947, 3.1)   # the simulator's start pose (FK of its start joints)


def paths(planner: Planner, n: int, payload: float):
    """The planner's optimal-timing inputs for n random goals: (path, Q, grid indices)."""
    cfg = planner.config
    dmp = planner.primitives['load_left']
    rng = np.random.default_rng(0)
    out = []
    while len(out) < n:
        g = np.array([rng.uniform(0.5, 2.0), rng.uniform(4.5, 6.5), rng.uniform(4.0, 4.8),
                      rng.uniform(0.5, 1.2)])
        path, refused = planner._dmp_path(dmp, 'load_left', np.array(START), g, dmp.tau,
                                          cfg.path_dt, cfg.optimal_finish_time)
        if refused:
            continue
        ik, refused = planner._reach(path, None, 'load_left', g, velocities=False)
        if refused:
            continue
        out.append((path, ik.q))
    return out


def ours(planner: Planner, path, Q, payload: float, bound: bool):
    if bound:
        cfg = planner.config
        idx, _, timed, _ = planner._path_timing(path, Q, payload, cfg.optimal_finish_time)
        return timed.duration
    # The plan alone: the same rows, one parameterize.
    cfg = planner.config
    idx, inner = planner._grid(len(path.t), cfg.path_dt, cfg.optimal_finish_time)
    has = inner >= 0
    pts = np.concatenate((idx, inner[has]))
    Qp = np.ascontiguousarray(Q[pts])
    Qsp, Qssp = planner.kin.joint_rates(Qp, path.vel[pts], path.acc[pts])
    effort = planner.kin.path_dynamics(Qp, Qsp, Qssp, payload)
    rows = planner._rows(path.t[pts], Qsp, Qssp, effort, True)
    from excavator_dmp_planner.planner import _take
    n = len(idx)
    return parameterize(_take(rows, slice(0, n))).duration


def peer(planner: Planner, path, Q, payload: float):
    """toppra on the same samples, grid and limits (the plan alone)."""
    kin, cfg = planner.kin, planner.config
    idx, _ = planner._grid(len(path.t), cfg.path_dt, cfg.optimal_finish_time)
    model, data = kin._model_with_payload(payload)
    spline = toppra.SplineInterpolator(path.t, Q)
    vlim = cfg.speed_margin * kin.velocity_limit
    alim = kin.acceleration_limit
    tlim = cfg.effort_margin * kin.effort_limit - kin.damping * vlim

    def inv_dyn(q, v, a):
        return pin.rnea(model, data, q, v, a)

    constraints = [tc.JointVelocityConstraint(np.stack((-vlim, vlim), 1)),
                   tc.JointAccelerationConstraint(np.stack((-alim, alim), 1)),
                   tc.JointTorqueConstraint(inv_dyn, np.stack((-tlim, tlim), 1), np.zeros(4),
                                            discretization_scheme=tc.DiscretizationType
                                            .Interpolation)]
    algo = toppra.algorithm.TOPPRA(constraints, spline, gridpoints=path.t[idx],
                                   solver_wrapper='seidel')
    sdd, sd, _ = algo.compute_parameterization(0.0, 0.0)
    if sd is None:
        return float('nan')
    s = path.t[idx]
    return float(np.sum(2.0 * np.diff(s) / (sd[:-1] + sd[1:])))


def timed(fn, *args):
    t0 = time.perf_counter()
    out = fn(*args)
    return time.perf_counter() - t0, out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--paths', type=int, default=50)
    ap.add_argument('--payload', type=float, default=1600.0, help='[kg] in the bucket')
    ns = ap.parse_args()
    planner = Planner(str(ROOT / 'library'))
    cases = paths(planner, ns.paths, ns.payload)
    # Interleaved, so that the machine's load falls on all three alike.
    t_both, t_one, t_peer, d_ours, d_peer = [], [], [], [], []
    for _ in range(3):
        for path, Q in cases:
            dt, _ = timed(ours, planner, path, Q, ns.payload, True)
            t_both.append(dt)
            dt, d = timed(ours, planner, path, Q, ns.payload, False)
            t_one.append(dt)
            d_ours.append(d)
            dt, d = timed(peer, planner, path, Q, ns.payload)
            t_peer.append(dt)
            d_peer.append(d)
    ms = {k: np.array(v) * 1e3 for k, v in (('both', t_both), ('one', t_one), ('peer', t_peer))}
    d_ours, d_peer = np.array(d_ours), np.array(d_peer)
    ok = np.isfinite(d_peer)
    print(f'machine: {os.cpu_count()} cores, Python {platform.python_version()}; '
          f'{len(cases)} paths x 3, load_left from the simulator start, {ns.payload:g} kg; '
          'load average ' + ' '.join(f'{v:.2f}' for v in os.getloadavg()))
    print('\n| solver | work | p50 [ms] | p99 [ms] | duration [s], mean |\n'
          '|---|---|---:|---:|---:|')
    print(f'| excavator_dmp_planner.timing | the plan and its bound (as plan_load), rows '
          f'included | {np.percentile(ms["both"], 50):.2f} | {np.percentile(ms["both"], 99):.2f}'
          f' | {np.mean(d_ours):.3f} |')
    print(f'| excavator_dmp_planner.timing | the plan alone, rows included | '
          f'{np.percentile(ms["one"], 50):.2f} | {np.percentile(ms["one"], 99):.2f} | '
          f'{np.mean(d_ours):.3f} |')
    print(f'| toppra 0.6.10, seidel | the plan alone, constraints included | '
          f'{np.percentile(ms["peer"], 50):.2f} | {np.percentile(ms["peer"], 99):.2f} | '
          f'{np.mean(d_peer[ok]):.3f} |')
    ratio = d_peer[ok] / d_ours[ok]
    print(f'\nplan alone: ours {np.median(ms["peer"]) / np.median(ms["one"]):.1f}x faster '
          f'(medians); toppra failed on {np.count_nonzero(~ok)} of {len(d_peer)}; its durations '
          f'over ours: median {np.median(ratio):.4f}, range {ratio.min():.4f} to '
          f'{ratio.max():.4f} (ours holds the limits at one more sample inside each segment)')


if __name__ == '__main__':
    main()
