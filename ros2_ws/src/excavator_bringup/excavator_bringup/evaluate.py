"""N autonomous loads against random trucks, with a table and a plot.

    evaluate [--n 20] [--seed S] --out DIR

The graph must be running (scripts/evaluate.sh starts it). For each load the simulator is reset
(full bucket, arm at its start pose) and the truck is put at a random pose within reach on either
side: its centre 5.0 to 7.0 m to the side of the machine (|y|), -1.0 to 2.5 m along it (x), yaw
within +-20 deg of parallel to the machine. (Closer than about 4.9 m no dump goal exists: the
bucket, which hangs up to 1.8 m below its pivot while it opens, must stay 0.3 m over the walls
and 0.15 m over the cab's roof, and that high the boom cannot reach in so far.) Then one load
runs as in the main job: a LoadTruck goal of one pass.
"""
import argparse
import contextlib
import json
import math
import os
from pathlib import Path
import sys
import time
from typing import Iterator, List, Optional, Tuple

from excavator_common.spin import background_node
import numpy as np
from rclpy.node import Node

from . import rss
from .demo import default_bag
from .load_run import LoadRunner, RunConfig
from .metrics import pose_error, summarize, Thresholds
from .shares import merge, mine, parse_share, read_worker


def random_truck(rng: np.random.Generator):
    side = rng.choice([-1.0, 1.0])
    return (float(rng.uniform(-1.0, 2.5)), float(side * rng.uniform(5.0, 7.0)),
            float(math.radians(rng.uniform(-20.0, 20.0))))


def seeded(seed: Optional[int], tag: str, n: int) -> Tuple[int, np.random.Generator]:
    """The run's seed (from the clock when None), printed, and its generator."""
    seed = seed if seed is not None else int(time.time()) % 100000
    print(f'[{tag}] {n} loads, seed {seed}', flush=True)
    return seed, np.random.default_rng(seed)


@contextlib.contextmanager
def load_runner(name: str) -> Iterator[Tuple[Node, LoadRunner]]:
    """A client node of the simulated graph (it reads the sim's ground truth: sim time) and its
    LoadRunner, quiet, with the library learned from the shipped demonstrations if it lacks
    them."""
    quiet: List[str] = []
    with background_node(name, use_sim_time=True) as node:
        runner = LoadRunner(node, RunConfig(record_states=False), Thresholds(),
                            log=quiet.append)
        runner.ensure_library({s: default_bag(s) for s in ('left', 'right')},
                              {s: default_bag(s, 'return') for s in ('left', 'right')})
        yield node, runner


def progress(i: int, n: int, ok: int, width: int = 30) -> str:
    done = int(width * i / n)
    return f'[{"#" * done}{"." * (width - done)}] {i}/{n} loads, {ok} succeeded'


def write_report(out: Path, rows, seed: int, wall: float) -> str:
    ok = [r for r in rows if r['success']]
    lines = [f'# Evaluation: {len(rows)} loads, seed {seed}', '',
             f'Success: {len(ok)}/{len(rows)} ({100.0 * len(ok) / max(1, len(rows)):.0f} %). '
             f'Wall time {wall / 60:.1f} min.', '',
             '| # | truck x, y [m], yaw [deg] | side | ok | failed step | delivered | spilled | '
             'cycle [s] | tracking RMS [cm] | clearance [m] | final err [cm] | truck est. err '
             '[cm] |', '|---|---|---|---|---|---:|---:|---:|---:|---:|---:|---:|']
    for i, r in enumerate(rows):
        t = r['truck_true']
        lines.append(
            f'| {r.get("load", i)} | {t[0]:.2f}, {t[1]:.2f}, {math.degrees(t[2]):.1f} | '
            f'{r["side"]} | '
            f'{"yes" if r["success"] else "no"} | {r["failed_step"] or "-"} | '
            f'{100 * r["delivered"]:.0f} % | {100 * r["spilled"]:.0f} % | '
            f'{r["cycle_time_s"]:.2f} | {100 * r["tracking_rms"]:.1f} | '
            f'{r["least_clearance"]:.3f} | {100 * r["final_error"]:.1f} | '
            f'{100 * r["truck_error"]:.1f} |')
    lines += ['', '| figure | median | 5 % | 95 % | min | max | n |',
              '|---|---:|---:|---:|---:|---:|---:|']
    for key, scale, unit in (('delivered', 100, '%'), ('spilled', 100, '%'),
                             ('cycle_time_s', 1, 's'), ('cycle_bound_s', 1, 's'),
                             ('tracking_rms', 100, 'cm'), ('least_clearance', 1, 'm'),
                             ('final_error', 100, 'cm'), ('truck_error', 100, 'cm')):
        s = summarize([r[key] for r in rows])
        lines.append(f'| {key} [{unit}] | {s["median"] * scale:.2f} | {s["p5"] * scale:.2f} | '
                     f'{s["p95"] * scale:.2f} | {s["min"] * scale:.2f} | '
                     f'{s["max"] * scale:.2f} | {s["n"]} |')
    failures = [(r.get('load', i), r) for i, r in enumerate(rows) if not r['success']]
    if failures:
        lines += ['', '## Failures', '']
        lines += [f'- load {i}: {r["failed_step"]}: {"; ".join(r["reasons"])}'
                  for i, r in failures]
    text = '\n'.join(lines) + '\n'
    (out / 'evaluation.md').write_text(text)
    (out / 'evaluation.json').write_text(json.dumps({'seed': seed, 'wall_s': wall,
                                                     'loads': rows}, indent=1))
    return text


def plot_report(out: Path, rows) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(1, 4, figsize=(16, 4))
    for ax, (key, scale, label) in zip(axes, (('delivered', 100, 'delivered [%]'),
                                              ('cycle_time_s', 1, 'cycle time [s]'),
                                              ('tracking_rms', 100, 'tracking RMS [cm]'),
                                              ('least_clearance', 1, 'least clearance [m]'))):
        v = [r[key] * scale for r in rows if math.isfinite(r[key])]
        ax.hist(v, bins=10, color='tab:blue', alpha=0.8)
        ax.set(xlabel=label, ylabel='loads')
        ax.grid(alpha=0.3)
    fig.suptitle(f'{sum(r["success"] for r in rows)}/{len(rows)} loads succeeded')
    fig.tight_layout()
    path = out / 'evaluation.png'
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path


RSS_FROM = 10       # the memory figures are judged from this load on (the first warm up)
RSS_SPREAD = 0.10   # what counts as flat: (most - least) over the RSS at load RSS_FROM


def write_rss(out: Path, samples: List[Tuple[int, dict]]) -> Optional[str]:
    """rss.csv (load, process, MiB after that load), rss.png, and a Markdown section: each
    process's RSS at load RSS_FROM, its least and most from then on, and whether it is flat."""
    if not samples:
        return None
    names = sorted({k for _, s in samples for k in s})
    with open(out / 'rss.csv', 'w') as f:
        f.write('load,process,rss_mib\n')
        for i, s in samples:
            f.writelines(f'{i},{k},{v:.2f}\n' for k, v in sorted(s.items()))
    series = {k: [s.get(k) for _, s in samples] for k in names}
    start = next((j for j, (i, _) in enumerate(samples) if i >= RSS_FROM), None)
    lines = ['', '## Memory: RSS after each load (rss.csv, rss.png)', '']
    if start is None:
        lines.append(f'Fewer than {RSS_FROM + 1} loads: not judged.')
    else:
        flat = rss.flatness(series, start)
        lines += [f'From load {samples[start][0]} to load {samples[-1][0]}; flat: a spread '
                  f'(most - least, over the RSS at load {samples[start][0]}) of at most '
                  f'{100 * RSS_SPREAD:.0f} %.', '',
                  '| process | RSS at start [MiB] | least [MiB] | most [MiB] | spread | flat |',
                  '|---|---:|---:|---:|---:|---|']
        for k, f in flat.items():
            lines.append(f'| {k} | {f["ref_mib"]:.1f} | {f["min_mib"]:.1f} | '
                         f'{f["max_mib"]:.1f} | {100 * f["spread"]:.1f} % | '
                         f'{"yes" if f["spread"] <= RSS_SPREAD else "NO"} |')
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(figsize=(10, 5))
    loads = [i for i, _ in samples]
    for k in names:
        ax.plot(loads, [float('nan') if v is None else v for v in series[k]], label=k)
    ax.set(xlabel='load', ylabel='RSS [MiB]', title='RSS of each process after each load')
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(out / 'rss.png', dpi=100)
    plt.close(fig)
    return '\n'.join(lines) + '\n'


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--n', type=int, default=20, help='number of loads')
    ap.add_argument('--seed', type=int, default=None, help='default: from the clock, printed')
    ap.add_argument('--out', required=True, help='output folder')
    ap.add_argument('--share', default='1:0', help="'W:w': run only the loads i with i %% W == "
                    'w (worker w of W); the trucks are the same as in the whole run')
    ap.add_argument('--merge', nargs='+', metavar='DIR', default=None,
                    help="merge the workers' outputs in these folders into --out (no graph)")
    ns = ap.parse_args(argv)
    if ns.merge:
        return merge_workers(Path(ns.out), [Path(d) for d in ns.merge], ns.n)
    try:
        share = parse_share(ns.share)
    except ValueError as exc:
        ap.error(str(exc))
    seed, rng = seeded(ns.seed, 'evaluate', ns.n)
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    rows = []
    wall0 = time.monotonic()
    todo = sum(mine(i, share) for i in range(ns.n))
    # The graph's processes (scripts/evaluate.sh's supervisor writes their pids there).
    log_dir = os.environ.get('PROCS_LOG_DIR')
    samples: List[Tuple[int, dict]] = []
    with load_runner('load_evaluation') as (_, runner):
        for i in range(ns.n):
            truck = random_truck(rng)
            if not mine(i, share):
                continue
            runner.reset(truck)
            m = runner.run()
            row = m.to_dict()
            row['load'] = i
            row['truck_true'] = list(truck)
            row['truck_error'] = pose_error(truck, m.truck_estimate)['position']
            rows.append(row)
            if log_dir:
                samples.append((i, rss.sample(Path(log_dir), extra=[os.getpid()])))
            print(progress(len(rows), todo, sum(r['success'] for r in rows)), flush=True)
    text = write_report(out, rows, seed, time.monotonic() - wall0)
    plot_report(out, rows)
    memory = write_rss(out, samples)
    if memory:
        text += memory
        with open(out / 'evaluation.md', 'a') as f:
            f.write(memory)
    print(text)
    return 0


def merge_workers(out: Path, dirs: List[Path], n: int) -> int:
    """One report from the workers' folders (their evaluation.json): every load once."""
    try:
        results = [read_worker(d) for d in dirs]
        seeds = {seed for seed, _, _ in results}
        if len(seeds) != 1:
            raise ValueError(f'the workers ran different seeds: {sorted(seeds)}')
        rows = merge([r for _, r, _ in results], n)
    except ValueError as exc:
        print(f'evaluate --merge: {exc}', file=sys.stderr)
        return 1
    out.mkdir(parents=True, exist_ok=True)
    # The workers ran side by side: the run took as long as the slowest.
    text = write_report(out, rows, seeds.pop(), max(w for _, _, w in results))
    plot_report(out, rows)
    print(text)
    return 0


if __name__ == '__main__':
    sys.exit(main())
