#!/usr/bin/env python3
"""Benchmark the excavator IK core against ikpy on the same chain; prints a markdown table.

Run with an interpreter that has numpy and pinocchio (pip 'pin') and, for the peer, ikpy:

    python3 -m venv /tmp/ikpy_venv
    /tmp/ikpy_venv/bin/pip install numpy==2.4.6 pin==4.1.0 ikpy==3.4.2
    /tmp/ikpy_venv/bin/python bench/bench_ik.py

Without ikpy the core rows are still measured. The ikpy chain is built from URDFLink objects
with the kinematic constants read from the pinocchio model by the core, and its FK is checked
against the core's FK before timing. ikpy cannot express the bucket pitch task q, so the peer
solves position-only IK of the bucket pivot for swing, boom and stick (3 joints), while the core
solves all four task coordinates; the comparison therefore slightly favours ikpy.
"""
import argparse
import math
import os
from pathlib import Path
import platform
import sys
import time

import numpy as np

# Import the project's core from the source tree, relative to this file (no install needed).
sys.path.insert(0, str(Path(__file__).resolve().parent.parent
                       / 'ros2_ws' / 'src' / 'excavator_description'))
from excavator_description.kinematics import ExcavatorKinematics  # noqa: E402, I100

try:
    import ikpy
    from ikpy.chain import Chain
    from ikpy.link import OriginLink, URDFLink
except ImportError:  # the core rows are still useful without the peer
    ikpy = None


def random_configs(kin: ExcavatorKinematics, n: int, rng: np.random.Generator) -> np.ndarray:
    """Return n joint configurations [rad] uniform in the limits (swing in [-pi, pi])."""
    cols = [rng.uniform(-math.pi, math.pi, n)]
    cols += [rng.uniform(kin.lower[i], kin.upper[i], n) for i in (1, 2, 3)]
    return np.column_stack(cols)


def build_ikpy_chain(kin: ExcavatorKinematics) -> 'Chain':
    """Return the swing-boom-stick chain as ikpy URDFLinks, from the core's model constants."""
    c = kin.kinematic_constants()
    zero = [0.0, 0.0, 0.0]
    links = [
        OriginLink(),
        URDFLink('swing_joint', c['swing_origin'], zero, rotation=[0, 0, 1]),
        URDFLink('boom_joint', c['boom_origin'], zero, rotation=[0, 1, 0],
                 bounds=(kin.lower[1], kin.upper[1])),
        URDFLink('stick_joint', c['stick_origin'], zero, rotation=[0, 1, 0],
                 bounds=(kin.lower[2], kin.upper[2])),
        # The pivot is fixed in the stick frame (bucket_frame is zero for this model).
        URDFLink('bucket_pivot', c['bucket_origin'] + c['bucket_frame'], zero,
                 joint_type='fixed'),
    ]
    return Chain(links, active_links_mask=[False, True, True, True, False], name='excavator')


def ikpy_full(q3: np.ndarray) -> list:
    return [0.0, float(q3[0]), float(q3[1]), float(q3[2]), 0.0]


def time_loop(fn, items) -> float:
    t0 = time.perf_counter()
    for item in items:
        fn(item)
    return time.perf_counter() - t0


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--n-core', type=int, default=5000, help='targets for the core ik()')
    parser.add_argument('--n-ikpy', type=int, default=300, help='targets for ikpy')
    parser.add_argument('--plan-points', type=int, default=1000)
    parser.add_argument('--plan-runs', type=int, default=31)
    parser.add_argument('--seed', type=int, default=0)
    args = parser.parse_args()

    kin = ExcavatorKinematics()
    rng = np.random.default_rng(args.seed)
    Q = random_configs(kin, args.n_core, rng)
    targets = kin.fk_batch(Q)
    # Warm-start seeds for the iterative rows: the solution perturbed by up to 0.2 rad a joint.
    near = Q + rng.uniform(-0.2, 0.2, Q.shape)
    near[:, 1:] = np.clip(near[:, 1:], kin.lower[1:], kin.upper[1:])
    nominal = kin.nominal
    rows = []

    def core_row(label, results, seconds, n, note):
        err = max(np.linalg.norm(kin.fk(r.q)[:3] - t[:3]) for r, t in zip(results, targets))
        fails = sum(not r.success for r in results)
        rows.append((label, n / seconds, err, fails, n, note))

    # Core, single point, closed-form seed + DLS Newton refinement (the default).
    res = [None] * args.n_core
    for i in range(min(200, args.n_core)):  # warm-up
        kin.ik(targets[i], nominal)
    t0 = time.perf_counter()
    for i in range(args.n_core):
        res[i] = kin.ik(targets[i], nominal)
    core_rate_s = time.perf_counter() - t0
    core_row('core `ik()` (closed form + DLS Newton), nominal seed', res, core_rate_s,
             args.n_core, '4 task coords')
    core_rate = args.n_core / core_rate_s

    # Core, pure DLS Newton from the seed (falls back to the closed form if it fails).
    n_seed = min(args.n_core, 2000)
    t0 = time.perf_counter()
    res_s = [kin.ik(targets[i], near[i], start='seed') for i in range(n_seed)]
    dt = time.perf_counter() - t0
    iters = np.mean([r.iterations for r in res_s])
    err = max(np.linalg.norm(kin.fk(r.q)[:3] - targets[i, :3]) for i, r in enumerate(res_s))
    rows.append(("core `ik(start='seed')` (DLS Newton), seed within 0.2 rad", n_seed / dt, err,
                 sum(not r.success for r in res_s), n_seed, f'{iters:.1f} iterations mean'))

    # Core, vectorised trajectory: per-point cost inside one call.
    traj_times = []
    for _ in range(5):
        t0 = time.perf_counter()
        traj = kin.ik_trajectory(targets, None, nominal)
        traj_times.append(time.perf_counter() - t0)
    dt = float(np.median(traj_times))
    err = float(np.abs(kin.fk_batch(np.nan_to_num(traj.q))[:, :3] - targets[:, :3]).max())
    rows.append((f'core `ik_trajectory()` per point ({args.n_core} points/call)',
                 args.n_core / dt, err, int(not traj.success), args.n_core,
                 'scattered targets; swing unwrapped'))

    ikpy_note = 'ikpy not installed'
    ikpy_rate = None
    if ikpy is not None:
        chain = build_ikpy_chain(kin)
        # The peer must compute the same kinematics: compare its FK with the core's.
        fk_gap = max(
            np.abs(chain.forward_kinematics(ikpy_full(q[:3]))[:3, 3] - kin.fk(q)[:3]).max()
            for q in Q[:50])
        n = min(args.n_ikpy, args.n_core)
        for label, seeds in (('nominal seed', np.tile(nominal, (n, 1))),
                             ('seed within 0.2 rad', near[:n])):
            sols = []
            t0 = time.perf_counter()
            for i in range(n):
                sols.append(chain.inverse_kinematics(
                    targets[i, :3], initial_position=ikpy_full(seeds[i, :3])))
            dt = time.perf_counter() - t0
            errs = []
            for i, sol in enumerate(sols):
                qj = np.array([sol[1], sol[2], sol[3], 0.0])
                errs.append(np.linalg.norm(kin.fk(qj)[:3] - targets[i, :3]))
            errs = np.array(errs)
            rows.append((f'ikpy {ikpy.__version__} `inverse_kinematics` (least_squares), {label}',
                         n / dt, float(errs.max()), int(np.count_nonzero(errs > 1e-6)), n,
                         '3 joints, position only'))
            if label == 'nominal seed':
                ikpy_rate = n / dt
        ikpy_note = f'ikpy chain FK vs core FK: max gap {fk_gap:.1e} m'

    # A 1000-point plan with velocities: a smooth swing-and-reach path inside the limits.
    m = args.plan_points
    s = np.linspace(0.0, 1.0, m)
    lo, hi = kin.lower[1:] + 0.1, kin.upper[1:] - 0.1
    a, b = rng.uniform(lo, hi), rng.uniform(lo, hi)
    Qp = np.column_stack([-1.5 + 3.0 * s, a + np.outer(s, b - a)])
    P = kin.fk_batch(Qp)
    V = np.einsum('nij,nj->ni', kin._jacobian_arrays(Qp), np.tile(np.r_[3.0, b - a], (m, 1)))
    kin.ik_trajectory(P, V, nominal)
    plan_times = []
    for _ in range(args.plan_runs):
        t0 = time.perf_counter()
        plan = kin.ik_trajectory(P, V, nominal)
        plan_times.append(time.perf_counter() - t0)
    plan_ms = 1e3 * np.array(plan_times)
    plan_err = float(np.abs(kin.fk_batch(plan.q)[:, :3] - P[:, :3]).max())

    env = {k: v for k, v in os.environ.items()
           if k.startswith(('OPENBLAS', 'OMP_', 'MKL_', 'GOTO_'))}
    import pinocchio
    print('## IK benchmark (bench/bench_ik.py)\n')
    print(f'- machine: {platform.processor() or platform.machine()}, {os.cpu_count()} CPUs '
          f'visible, Python {platform.python_version()}, numpy {np.__version__}, '
          f'pinocchio {pinocchio.__version__}' + (f', ikpy {ikpy.__version__}' if ikpy else ''))
    print(f'- BLAS/thread env vars: {env if env else "none set"}')
    print(f'- targets: FK of random joint configurations inside the limits (seed {args.seed}); '
          f'{ikpy_note}')
    print('- error: max |FK(q) - target| of the pivot [m], FK by pinocchio on the same model; '
          'fails: success False (core) or error > 1e-6 m (ikpy)\n')
    print('| solver | solves/s | max error [m] | fails | N | note |')
    print('|---|---:|---:|---:|---:|---|')
    for label, rate, err, fails, n, note in rows:
        print(f'| {label} | {rate:,.0f} | {err:.1e} | {fails} | {n} | {note} |')
    if ikpy_rate:
        print(f'\nSpeed ratio core `ik()` / ikpy (both nominal seed): '
              f'{core_rate / ikpy_rate:,.0f}x (target: 100x)')
    print(f'\nPlan with velocities (`ik_trajectory`, {m} points, {args.plan_runs} runs):'
          f' median {np.median(plan_ms):.2f} ms, min {plan_ms.min():.2f} ms, '
          f'max {plan_ms.max():.2f} ms (target < 10 ms); success {plan.success}, '
          f'max error {plan_err:.1e} m')


if __name__ == '__main__':
    main()
