"""scripts/evaluate.sh over Ray: each worker a Ray task that runs one share of the loads.

    evaluate_ray --address ADDR|local --workers W --n N --seed S --out DIR --library DIR

Ray (pinned in requirements.txt) places the tasks on the cluster's hosts; each task runs
`scripts/evaluate.sh N --single-pass --seed S --share W:w --domain auto` there (its own graph
on a free ROS domain, with its own copy of the library), and returns the worker's
evaluation.json and the end of its log. This driver writes them into DIR/worker_w/ and
merges them as evaluate --merge does. Every host needs this repository at the same path, set
up with scripts/setup.sh.

`--address local` starts a cluster on this machine for this run (W worker processes). On
several hosts: `ray start --head --port 6379` on one, `ray start --address HEAD:6379` on the
others, then `scripts/evaluate.sh N --single-pass --workers W --ray HEAD:6379` anywhere in
the cluster.
"""
import argparse
import os
from pathlib import Path
import subprocess
import sys
import tempfile
import time
from typing import Dict

from .evaluate import merge_workers


def run_share(root: str, n: int, seed: int, workers: int, index: int,
              library: str) -> Dict[str, str]:
    """One worker's share, on whatever host Ray put it: its evaluation.json (text), its log's
    end, its exit status and the host's name."""
    script = Path(root) / 'scripts' / 'evaluate.sh'
    if not script.exists():
        return {'rc': '1', 'json': '', 'host': os.uname().nodename,
                'log': f'{script} does not exist on this host: every host of the cluster needs '
                       'the repository at the same path, set up (scripts/setup.sh)'}
    with tempfile.TemporaryDirectory(prefix=f'eval_w{index}_') as tmp:
        out = Path(tmp) / 'out'
        lib = Path(tmp) / 'library'
        if Path(library).is_dir():
            subprocess.run(['cp', '-r', library, str(lib)], check=True)
        proc = subprocess.run(['bash', str(script), str(n), '--single-pass', '--seed',
                               str(seed), '--share',
                               f'{workers}:{index}', '--domain', 'auto', '--out', str(out),
                               '--library', str(lib)],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        result = out / 'evaluation.json'
        return {'rc': str(proc.returncode), 'host': os.uname().nodename,
                'json': result.read_text() if result.exists() else '',
                'log': proc.stdout[-4000:]}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--address', required=True,
                    help="the Ray cluster's address (HOST:PORT, or auto), or local")
    ap.add_argument('--workers', type=int, required=True, help='Ray tasks (shares of the loads)')
    ap.add_argument('--n', type=int, required=True, help='number of loads')
    ap.add_argument('--seed', type=int, required=True)
    ap.add_argument('--out', required=True, help='output folder')
    ap.add_argument('--library', required=True, help='the library each worker starts from')
    ap.add_argument('--root', default=str(Path(__file__).resolve().parents[4]),
                    help="this repository's path, the same on every host (evaluate.sh gives it)")
    ns = ap.parse_args(argv)
    if ns.workers < 1 or ns.n < 1:
        ap.error('--workers and --n must be >= 1')
    import ray
    root = ns.root
    if ns.address == 'local':
        ray.init(num_cpus=ns.workers, include_dashboard=False, log_to_driver=False)
    else:
        ray.init(address=ns.address, log_to_driver=False)
    task = ray.remote(num_cpus=1)(run_share)
    t0 = time.monotonic()
    print(f'[evaluate_ray] {ns.n} loads, seed {ns.seed}, on {ns.workers} Ray tasks '
          f'({ray.cluster_resources().get("CPU", 0):g} CPUs in the cluster)', flush=True)
    futures = [task.remote(root, ns.n, ns.seed, ns.workers, w, ns.library)
               for w in range(ns.workers)]
    out = Path(ns.out)
    dirs, rc = [], 0
    for w, res in enumerate(ray.get(futures)):
        d = out / f'worker_{w}'
        d.mkdir(parents=True, exist_ok=True)
        (d / 'worker.log').write_text(res['log'])
        if res['json']:
            (d / 'evaluation.json').write_text(res['json'])
        print(f'[evaluate_ray] worker {w} on {res["host"]}: exit {res["rc"]}', flush=True)
        if res['rc'] != '0':
            rc = 1
            print(res['log'][-1500:], file=sys.stderr)
        dirs.append(d)
    ray.shutdown()
    print(f'[evaluate_ray] {time.monotonic() - t0:.0f} s of wall time', flush=True)
    return merge_workers(out, dirs, ns.n) or rc


if __name__ == '__main__':
    sys.exit(main())
