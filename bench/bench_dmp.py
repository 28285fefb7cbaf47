"""Benchmark this project's DMP core against pydmps 0.2 and movement_primitives 0.9.1.

One 4-DOF, 1000-sample demonstration (the synthetic 4 s truck-loading swing), 50 basis
functions per dimension for every library, each with its own default gains.  Measured:
learn time, plan time for 1000 output samples spanning the demo duration tau, the
reproduction RMS against the analytic demo at each library's own output times, and for a
new goal the end error of the last planned sample and whether the plan still moves at
t = tau.  Timings are medians over --repeats runs after warm-up, in one process.

Run in the bench-only venv (see bench/setup_bench_venv.sh):

    .venv-bench/bin/python bench/bench_dmp.py [--repeats 50]
"""

import argparse
import os
from pathlib import Path
import platform
import sys
import time
from typing import Callable, Dict, List, Optional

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


def median_time(func: Callable[[], object], repeats: int, warmup: int = 3) -> float:
    """Return the median wall time of func() in seconds."""
    for _ in range(warmup):
        func()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def cold_time(func: Callable[[], object], repeats: int) -> float:
    """Median time of func() with the core's memo caches cleared before every run."""
    times = []
    for _ in range(repeats):
        core_dmp._integrator.cache_clear()
        core_demo._savgol_matrices.cache_clear()
        core_demo._toeplitz.cache_clear()
        start = time.perf_counter()
        func()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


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
        'samples': int(pos.shape[0]),
    }


def bench_core(t: np.ndarray, y: np.ndarray, goal: np.ndarray, repeats: int) -> List[Dict]:
    """Benchmark this core; learn includes preprocessing (resampling check, S-G)."""
    dt = DURATION / (SAMPLES - 1)
    # No trimming, so that every library learns exactly the same 1000 samples.
    kwargs = {'trim': False}
    learn = median_time(lambda: DMP.fit([(t, y)], preprocess_kwargs=kwargs), repeats)
    with_rms = median_time(lambda: DMP.fit([(t, y)], preprocess_kwargs=kwargs).fit_rms,
                           repeats)
    cold = cold_time(lambda: DMP.fit([(t, y)], preprocess_kwargs=kwargs).fit_rms, repeats)
    learn_trim = median_time(lambda: DMP.fit([(t, y)]), repeats)
    dmp = DMP.fit([(t, y)], preprocess_kwargs=kwargs)

    def fixed(g: np.ndarray):
        return dmp.plan(dmp.x0, g, tau=DURATION, dt=dt, max_duration=DURATION)

    plan_time = median_time(lambda: fixed(dmp.g), repeats)
    repro, moved = fixed(dmp.g), fixed(goal)
    rows = [{'library': 'excavator_dmp_planner (this core)',
             'step': 'exact LTI, vectorised', 'learn': learn, 'plan': plan_time,
             'note': (f'learn = fit weights (fit_rms deferred to first access); '
                      f'learn + fit_rms {1e3 * with_rms:.3f} ms; the same with memo caches '
                      f'cleared (S-G matrices, integrator) {1e3 * cold:.3f} ms; '
                      f'learn with idle trimming {1e3 * learn_trim:.3f} ms'),
             **evaluate(repro.t, repro.pos, repro.vel[-1], moved.pos, moved.vel[-1], goal)}]
    converged_time = median_time(lambda: dmp.plan(dmp.x0, goal, dt=dt), repeats)
    conv = dmp.plan(dmp.x0, goal, dt=dt)
    rows.append({'library': 'excavator_dmp_planner, plan until converged',
                 'step': 'exact LTI, vectorised', 'learn': learn, 'plan': converged_time,
                 'note': (f'new-goal plan ends at t = {conv.t[-1]:.2f} s '
                          f'({conv.t[-1] / DURATION:.2f} tau), reached={conv.reached}; '
                          f'plan time for {conv.t.shape[0]} samples'),
                 **evaluate(repro.t, repro.pos, repro.vel[-1], conv.pos, conv.vel[-1], goal)})
    return rows


def bench_pydmps(y: np.ndarray, goal: np.ndarray, repeats: int) -> Optional[Dict]:
    """Benchmark pydmps 0.2 DMPs_discrete (Euler steps, normalised time)."""
    try:
        from pydmps.dmp_discrete import DMPs_discrete
    except ImportError as error:
        print(f'pydmps not available: {error}')
        return None
    dt = 1.0 / SAMPLES  # pydmps integrates int(1 / dt) = 1000 steps over run_time 1

    def learn():
        dmp = DMPs_discrete(n_dmps=4, n_bfs=N_BASIS, dt=dt)
        dmp.imitate_path(y_des=y.T.copy())
        return dmp

    learn_time = median_time(learn, repeats)
    dmp = learn()
    plan_time = median_time(dmp.rollout, repeats)
    y_track, dy_track, _ = dmp.rollout()
    y_track, dy_track = y_track.copy(), dy_track.copy()
    # Step k returns the state after k + 1 steps; normalised time -> seconds.
    times = DURATION * dt * (np.arange(y_track.shape[0]) + 1.0)
    dmp.goal = goal.copy()
    g_track, gd_track, _ = dmp.rollout()
    return {'library': 'pydmps 0.2 DMPs_discrete', 'step': 'Euler (Python loop)',
            'learn': learn_time, 'plan': plan_time, 'note': 'defaults: ay=25, ax=1',
            **evaluate(times, y_track, dy_track[-1] / DURATION, g_track,
                       gd_track[-1] / DURATION, goal)}


def bench_movement_primitives(t: np.ndarray, y: np.ndarray, goal: np.ndarray,
                              repeats: int) -> Optional[Dict]:
    """Benchmark movement_primitives 0.9.1 dmp.DMP with its default step."""
    try:
        from movement_primitives.dmp import DMP as MpDMP
        from movement_primitives.dmp._dmp import DEFAULT_DMP_STEP_FUNCTION
    except ImportError as error:
        print(f'movement_primitives not available: {error}')
        return None
    dt = DURATION / (SAMPLES - 1)

    def learn():
        dmp = MpDMP(n_dims=4, execution_time=DURATION, dt=dt, n_weights_per_dim=N_BASIS)
        dmp.imitate(t, y)
        return dmp

    learn_time = median_time(learn, repeats)
    dmp = learn()
    # run_t half a step short of tau: np.arange then yields exactly 1000 samples 0..tau.
    run_t = DURATION - 0.5 * dt
    plan_time = median_time(lambda: dmp.open_loop(run_t=run_t), repeats)
    times, pos = dmp.open_loop(run_t=run_t)
    dmp.configure(goal_y=goal.copy())
    _, goal_pos = dmp.open_loop(run_t=run_t)
    goal_vel = (goal_pos[-1] - goal_pos[-2]) / dt
    vel = (pos[-1] - pos[-2]) / dt
    return {'library': 'movement_primitives 0.9.1 dmp.DMP', 'step': DEFAULT_DMP_STEP_FUNCTION,
            'learn': learn_time, 'plan': plan_time, 'note': 'defaults: alpha_y=25, z(tau)=0.01',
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


def print_table(rows: List[Dict]) -> None:
    """Print a markdown table plus speed ratios of the core against each peer."""
    print('| library | step | learn [ms] | plan [ms] | samples | repro RMS xyz [mm] '
          '| repro RMS q [mrad] | new goal: end err xyz [mm] | q [mrad] | moving at tau |')
    print('|---|---|---:|---:|---:|---:|---:|---:|---:|---|')
    for row in rows:
        print(f'| {row["library"]} | {row["step"]} | {1e3 * row["learn"]:.3f} '
              f'| {1e3 * row["plan"]:.3f} | {row["samples"]} | {row["rms_xyz_mm"]:.2f} '
              f'| {row["rms_q_mrad"]:.2f} | {row["end_xyz_mm"]:.2f} | {row["end_q_mrad"]:.2f} '
              f'| {"yes" if row["moving"] else "no"} |')
    print()
    for row in rows:
        print(f'- {row["library"]}: {row["note"]}')
    core = rows[0]
    print()
    for peer in rows[2:]:
        print(f'- vs {peer["library"]}: learn {peer["learn"] / core["learn"]:.1f}x faster, '
              f'plan {peer["plan"] / core["plan"]:.1f}x faster (same 1000 samples)')


def main() -> None:
    """Run all benchmarks and print the table."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument('--repeats', type=int, default=50, help='timed runs per figure')
    args = parser.parse_args()
    t = np.linspace(0.0, DURATION, SAMPLES)
    y = loading_motion(t, DURATION)
    goal = y[-1] + NEW_GOAL_OFFSET
    rows = bench_core(t, y, goal, args.repeats)
    for row in (bench_pydmps(y, goal, args.repeats),
                bench_movement_primitives(t, y, goal, args.repeats)):
        if row is not None:
            rows.append(row)
    print(versions())
    print(f'Demo: {SAMPLES} samples over {DURATION} s, 4 DOF, {N_BASIS} basis functions; '
          f'new goal = demo goal + {NEW_GOAL_OFFSET.tolist()}; '
          f'median of {args.repeats} runs.\n')
    print_table(rows)


if __name__ == '__main__':
    main()
