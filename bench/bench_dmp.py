"""Benchmark this project's DMP core against pydmps 0.2 and movement_primitives 0.9.1.

One 4-DOF, 1000-sample demonstration (the synthetic 4 s truck-loading swing), 50 basis
functions per dimension for every library, each with its own default gains.  Measured:
learn time, plan time for 1000 output samples spanning the demo duration tau, the
reproduction RMS against the analytic demo at each library's own output times, and for a
new goal the end error of the last planned sample and whether the plan still moves at
t = tau.

Timing, robust against a shared, busy machine: after warm-up, every learn (and then every
plan) of every library runs once per round, in an order that rotates from round to round,
for --repeats rounds in one process, so that load which comes and goes falls on all the
libraries alike.  In its turn a function runs as a block of calls, at least two and enough
to fill 5 ms.  The first call of a block, just after the other libraries' code, is slower,
most so for short calls (the core's learn takes 1.5 times as long on the development
machine): it is reported apart ("first call"), and the round's value is the median of
the block's other calls, the steady state that timeit-style figures give.  Each figure is
the median over the rounds, with the 10th to 90th percentile beside it.  A speed ratio
is the ratio of the medians; its spread is that of the ratios within each round (both
libraries timed within a second of each other), 10th to 90th percentile.  Under heavy
load (a load average well above the 2 cores) the peers' times grow more than the
core's (their calls are longer and preempted more often), and so do the ratios: compare
runs at a low load average (printed).

OpenBLAS runs on one thread unless OPENBLAS_NUM_THREADS is set: movement_primitives'
regression (a 50 x 1000 Gram matrix) is threaded otherwise, and on two busy cores its
threads wait for each other (from 8.7 ms to over 100 ms a learn on the development
machine) and keep spinning into the next library's turn.  Problems this small gain
nothing from threads.

Run in the bench-only venv (see bench/setup_bench_venv.sh):

    .venv-bench/bin/python bench/bench_dmp.py [--repeats 50]
"""

import argparse
import math
import os
from pathlib import Path
import platform
import sys
import time
from typing import Callable, Dict, List, Optional, Tuple

# Before numpy is imported (here or by the core): see the module docstring.
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')

CORE_PACKAGE = Path(__file__).resolve().parents[1] / 'ros2_ws' / 'src' / 'excavator_dmp_planner'
sys.path.insert(0, str(CORE_PACKAGE))

from excavator_dmp_planner import demo as core_demo  # noqa: E402
from excavator_dmp_planner import dmp as core_dmp  # noqa: E402
from excavator_dmp_planner.demo import loading_motion  # noqa: E402
from excavator_dmp_planner.dmp import DMP  # noqa: E402
import numpy as np  # noqa: E402

DURATION = 4.0
SAMPLES = 1000
N_BASIS = 50
NEW_GOAL_OFFSET = np.array([-0.5, 0.5, -0.4, 0.2])
MOVING_SPEED = 5e-3  # [m/s]: "still moving" above this speed at the last sample
CORE = 'excavator_dmp_planner'
CONVERGED = 'excavator_dmp_planner, plan until converged'
PYDMPS = 'pydmps 0.2 DMPs_discrete'
MP = 'movement_primitives 0.9.1 dmp.DMP'

BLOCK_S = 5e-3  # [s] a function's turn in a round: at least 2 calls and this long

# name -> (function to time, untimed preparation run before each call or None)
Timed = Dict[str, Tuple[Callable[[], object], Optional[Callable[[], None]]]]


def interleaved_times(funcs: Timed, repeats: int, warmup: int = 3
                      ) -> Tuple[Dict[str, np.ndarray], Dict[str, np.ndarray]]:
    """Per-round times [s] of every function: (steady state, first call of the block)."""
    names = list(funcs)
    calls = {}
    for name in names:
        func, before = funcs[name]
        spent = []
        for _ in range(warmup):
            if before is not None:
                before()
            start = time.perf_counter()
            func()
            spent.append(time.perf_counter() - start)
        calls[name] = 1 + max(1, int(math.ceil(BLOCK_S / min(spent))))
    steady = {name: np.empty(repeats) for name in names}
    first = {name: np.empty(repeats) for name in names}
    for round_ in range(repeats):
        shift = round_ % len(names)
        for name in names[shift:] + names[:shift]:
            func, before = funcs[name]
            block = np.empty(calls[name])
            for k in range(calls[name]):
                if before is not None:
                    before()
                start = time.perf_counter()
                func()
                block[k] = time.perf_counter() - start
            first[name][round_] = block[0]
            steady[name][round_] = np.median(block[1:])
    return steady, first


def clear_core_caches() -> None:
    """Clear the core's memo caches: basis, S-G matrices, integrators."""
    core_dmp._basis.cache_clear()
    core_dmp._integrator.cache_clear()
    core_demo._savgol_matrices.cache_clear()
    core_demo._toeplitz.cache_clear()


def evaluate(times: np.ndarray, pos: np.ndarray, vel_last: np.ndarray,
             goal_pos: np.ndarray, goal_vel_last: np.ndarray, goal: np.ndarray) -> Dict:
    """Return accuracy figures of a reproduction and a new-goal plan."""
    truth = loading_motion(times, DURATION)
    err = pos - truth
    end = goal_pos[-1] - goal
    return {
        'rms_xyz_mm': 1e3 * float(np.sqrt(np.mean(err[:, :3] ** 2))),
        'rms_q_mrad': 1e3 * float(np.sqrt(np.mean(err[:, 3] ** 2))),
        'end_xyz_mm': 1e3 * float(np.linalg.norm(end[:3])),
        'end_q_mrad': 1e3 * float(abs(end[3])),
        'moving': bool(np.linalg.norm(goal_vel_last[:3]) > MOVING_SPEED
                       or abs(goal_vel_last[3]) > MOVING_SPEED),
    }


def setup_core(t: np.ndarray, y: np.ndarray, goal: np.ndarray,
               learn: Timed, plan: Timed) -> List[Dict]:
    """Register the core's timings; learn includes preprocessing (resampling check, S-G)."""
    dt = DURATION / (SAMPLES - 1)
    # No trimming, so that every library learns exactly the same 1000 samples.
    kwargs = {'trim': False}
    learn[CORE] = (lambda: DMP.fit([(t, y)], preprocess_kwargs=kwargs), None)
    learn['core + fit_rms'] = (
        lambda: DMP.fit([(t, y)], preprocess_kwargs=kwargs).fit_rms, None)
    learn['core + fit_rms, caches cleared'] = (
        lambda: DMP.fit([(t, y)], preprocess_kwargs=kwargs).fit_rms, clear_core_caches)
    learn['core, idle trimming'] = (lambda: DMP.fit([(t, y)]), None)
    dmp = DMP.fit([(t, y)], preprocess_kwargs=kwargs)

    def fixed(g: np.ndarray):
        return dmp.plan(dmp.x0, g, tau=DURATION, dt=dt, max_duration=DURATION)

    plan[CORE] = (lambda: fixed(dmp.g), None)
    plan[CONVERGED] = (lambda: dmp.plan(dmp.x0, goal, dt=dt), None)
    repro, moved = fixed(dmp.g), fixed(goal)
    conv = dmp.plan(dmp.x0, goal, dt=dt)
    return [
        {'library': CORE, 'step': 'exact LTI, vectorised', 'learn': CORE, 'plan': CORE,
         'samples': repro.t.shape[0],
         'note': ('learn = DMP.fit, the weights; fit_rms (one reproduction of the demo) '
                  'is computed on first access: "core + fit_rms"'),
         **evaluate(repro.t, repro.pos, repro.vel[-1], moved.pos, moved.vel[-1], goal)},
        {'library': CONVERGED, 'step': 'same', 'learn': CORE, 'plan': CONVERGED,
         'samples': conv.t.shape[0],
         'note': (f'new-goal plan ends at t = {conv.t[-1]:.2f} s '
                  f'({conv.t[-1] / DURATION:.2f} tau), reached={conv.reached}'),
         **evaluate(repro.t, repro.pos, repro.vel[-1], conv.pos, conv.vel[-1], goal)}]


def setup_pydmps(y: np.ndarray, goal: np.ndarray, learn: Timed,
                 plan: Timed) -> Optional[Dict]:
    """Register pydmps 0.2 DMPs_discrete (Euler steps, normalised time)."""
    try:
        from pydmps.dmp_discrete import DMPs_discrete
    except ImportError as error:
        print(f'pydmps not available: {error}')
        return None
    dt = 1.0 / SAMPLES  # pydmps integrates int(1 / dt) = 1000 steps over run_time 1

    def fit():
        dmp = DMPs_discrete(n_dmps=4, n_bfs=N_BASIS, dt=dt)
        dmp.imitate_path(y_des=y.T.copy())
        return dmp

    dmp = fit()
    learn[PYDMPS] = (fit, None)
    plan[PYDMPS] = (dmp.rollout, None)
    y_track, dy_track, _ = dmp.rollout()
    y_track, dy_track = y_track.copy(), dy_track.copy()
    # Step k returns the state after k + 1 steps; normalised time -> seconds.
    times = DURATION * dt * (np.arange(y_track.shape[0]) + 1.0)
    shifted = fit()  # the timed rollouts keep running the demo goal
    shifted.goal = goal.copy()
    g_track, gd_track, _ = shifted.rollout()
    return {'library': PYDMPS, 'step': 'Euler, Python loop', 'learn': PYDMPS, 'plan': PYDMPS,
            'samples': y_track.shape[0], 'note': 'defaults: ay=25, ax=1',
            **evaluate(times, y_track, dy_track[-1] / DURATION, g_track,
                       gd_track[-1] / DURATION, goal)}


def setup_movement_primitives(t: np.ndarray, y: np.ndarray, goal: np.ndarray,
                              learn: Timed, plan: Timed) -> Optional[Dict]:
    """Register movement_primitives 0.9.1 dmp.DMP with its default step."""
    try:
        from movement_primitives.dmp import DMP as MpDMP
        from movement_primitives.dmp._dmp import DEFAULT_DMP_STEP_FUNCTION
    except ImportError as error:
        print(f'movement_primitives not available: {error}')
        return None
    dt = DURATION / (SAMPLES - 1)

    def fit():
        dmp = MpDMP(n_dims=4, execution_time=DURATION, dt=dt, n_weights_per_dim=N_BASIS)
        dmp.imitate(t, y)
        return dmp

    dmp = fit()
    # run_t half a step short of tau: np.arange then yields exactly 1000 samples 0..tau.
    run_t = DURATION - 0.5 * dt
    learn[MP] = (fit, None)
    plan[MP] = (lambda: dmp.open_loop(run_t=run_t), None)
    times, pos = dmp.open_loop(run_t=run_t)
    shifted = fit()
    shifted.configure(goal_y=goal.copy())
    _, goal_pos = shifted.open_loop(run_t=run_t)
    goal_vel = (goal_pos[-1] - goal_pos[-2]) / dt
    vel = (pos[-1] - pos[-2]) / dt
    return {'library': MP, 'step': DEFAULT_DMP_STEP_FUNCTION, 'learn': MP, 'plan': MP,
            'samples': pos.shape[0], 'note': 'defaults: alpha_y=25, z(tau)=0.01',
            **evaluate(times, pos, vel, goal_pos, goal_vel, goal)}


def versions() -> str:
    """Describe library versions and the machine, for the record."""
    import importlib.metadata as md
    found = []
    for name in ('numpy', 'scipy', 'pydmps', 'movement_primitives', 'cython'):
        try:
            found.append(f'{name} {md.version(name)}')
        except md.PackageNotFoundError:
            found.append(f'{name} missing')
    blas = {k: v for k, v in os.environ.items() if k.startswith('OPENBLAS')}
    return (f'Python {platform.python_version()}, {", ".join(found)}; '
            f'{os.cpu_count()} CPUs ({platform.processor() or platform.machine()}); '
            f'OPENBLAS env: {blas or "none"}')


def ms(values: np.ndarray) -> str:
    """Median [ms] with the 10th to 90th percentile."""
    p10, p50, p90 = 1e3 * np.percentile(values, [10, 50, 90])
    return f'{p50:.3f} ms ({p10:.3f} to {p90:.3f})'


def ratio(peer: np.ndarray, core: np.ndarray) -> Tuple[float, float, float]:
    """Ratio of the medians, and the 10th and 90th percentiles of the per-round ratios."""
    p10, p90 = np.percentile(peer / core, [10, 90])
    return float(np.median(peer) / np.median(core)), float(p10), float(p90)


def print_results(rows: List[Dict], learn: Dict[str, np.ndarray],
                  plan: Dict[str, np.ndarray], learn_first: Dict[str, np.ndarray]) -> None:
    """Print the table of docs/BENCHMARKS.md, the spreads and the speed ratios."""
    print('| library | step | learn [ms] | plan [ms] | repro RMS xyz [mm] '
          '| repro RMS q [mrad] | new goal end err xyz [mm] | q [mrad] | moving at tau |')
    print('|---|---|---:|---:|---:|---:|---:|---:|---|')
    for row in rows:
        plan_ms = f'{1e3 * np.median(plan[row["plan"]]):.3f}'
        if row['samples'] != SAMPLES:
            plan_ms += f' ({row["samples"]} samples)'
        print(f'| {row["library"]} | {row["step"]} | {1e3 * np.median(learn[row["learn"]]):.3f} '
              f'| {plan_ms} | {row["rms_xyz_mm"]:.2f} '
              f'| {row["rms_q_mrad"]:.2f} | {row["end_xyz_mm"]:.2f} | {row["end_q_mrad"]:.2f} '
              f'| {"yes" if row["moving"] else "no"} |')
    print('\nMedians over the rounds, with the 10th to 90th percentile:')
    for name, values in learn.items():
        print(f'- learn, {name}: {ms(values)}; first call {ms(learn_first[name])}')
    for name, values in plan.items():
        print(f'- plan, {name}: {ms(values)}')
    for row in rows:
        if 'note' in row:
            print(f'- {row["library"]}: {row["note"]}')
    print()
    for peer in (PYDMPS, MP):
        if peer not in learn:
            continue
        lr, lr10, lr90 = ratio(learn[peer], learn[CORE])
        fr, fr10, fr90 = ratio(learn_first[peer], learn_first[CORE])
        pr, pr10, pr90 = ratio(plan[peer], plan[CORE])
        print(f'- vs {peer}: learn {lr:.1f}x faster (per round {lr10:.1f}x to {lr90:.1f}x; '
              f'first calls {fr:.1f}x, per round {fr10:.1f}x to {fr90:.1f}x), '
              f'plan {pr:.1f}x faster (per round {pr10:.1f}x to {pr90:.1f}x); '
              f'same 1000 samples')


def main() -> None:
    """Run all benchmarks and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=50, help='timed rounds')
    args = parser.parse_args()
    t = np.linspace(0.0, DURATION, SAMPLES)
    y = loading_motion(t, DURATION)
    goal = y[-1] + NEW_GOAL_OFFSET
    learn_funcs: Timed = {}
    plan_funcs: Timed = {}
    rows = setup_core(t, y, goal, learn_funcs, plan_funcs)
    for row in (setup_pydmps(y, goal, learn_funcs, plan_funcs),
                setup_movement_primitives(t, y, goal, learn_funcs, plan_funcs)):
        if row is not None:
            rows.append(row)
    load_before = os.getloadavg()
    learn, learn_first = interleaved_times(learn_funcs, args.repeats)
    plan, _ = interleaved_times(plan_funcs, args.repeats)
    load_after = os.getloadavg()
    print(versions())
    print(f'Demo: {SAMPLES} samples over {DURATION} s, 4 DOF, {N_BASIS} basis functions; '
          f'new goal = demo goal + {NEW_GOAL_OFFSET.tolist()}; median of {args.repeats} '
          f'interleaved rounds; OPENBLAS_NUM_THREADS={os.environ["OPENBLAS_NUM_THREADS"]}; '
          f'1-min load average {load_before[0]:.2f} before, '
          f'{load_after[0]:.2f} after.\n')
    print_results(rows, learn, plan, learn_first)


if __name__ == '__main__':
    main()
