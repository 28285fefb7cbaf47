"""Evaluations over several workers: which loads a worker runs, and the merge (no rclpy).

A seed fixes the whole sequence of random draws (a truck per load); worker w of W runs the
loads i with i % W == w, drawing every load's truck in order and skipping the others, so that
load i is the same truck whatever W is. Each worker runs its own graph on its own ROS domain,
and every load starts from a reset in lockstep sim time, so a load's figures do not depend on
which worker ran it, nor on how busy the machine was. The merge puts the workers' rows back in
load order and checks that every load is there once.
"""
import json
from pathlib import Path
from typing import Dict, List, Sequence, Tuple


def parse_share(text: str) -> Tuple[int, int]:
    """'W:w' -> (W, w): worker w (0-based) of W. Raises ValueError with the reason."""
    try:
        total, index = (int(v) for v in text.split(':'))
    except ValueError:
        raise ValueError(f"a share is 'W:w' (worker w of W, from 0), got {text!r}") from None
    if total < 1 or not 0 <= index < total:
        raise ValueError(f'a share W:w needs W >= 1 and 0 <= w < W, got {text!r}')
    return total, index


def mine(load: int, share: Tuple[int, int]) -> bool:
    """Does the worker of `share` run load `load` (0-based)?"""
    total, index = share
    return load % total == index


def merge(rows_by_worker: Sequence[Sequence[Dict]], n: int) -> List[Dict]:
    """The workers' rows (each with its 'load' index) in load order; every load 0..n-1 exactly
    once, or ValueError naming what is missing or repeated."""
    rows = [r for rows in rows_by_worker for r in rows]
    seen: Dict[int, int] = {}
    for r in rows:
        seen[int(r['load'])] = seen.get(int(r['load']), 0) + 1
    missing = [i for i in range(n) if i not in seen]
    twice = sorted(i for i, k in seen.items() if k > 1)
    extra = sorted(i for i in seen if not 0 <= i < n)
    if missing or twice or extra:
        raise ValueError(f'the workers did not run every load once: missing {missing}, '
                         f'repeated {twice}, out of range {extra}')
    return sorted(rows, key=lambda r: int(r['load']))


def read_worker(path: Path) -> Tuple[int, List[Dict], float]:
    """(seed, rows, wall time [s]) of a worker's evaluation.json; ValueError if it is missing
    or unreadable."""
    f = Path(path) / 'evaluation.json'
    try:
        data = json.loads(f.read_text())
        return int(data['seed']), list(data['loads']), float(data.get('wall_s', 0.0))
    except (OSError, ValueError, KeyError, TypeError) as exc:
        raise ValueError(f'{f}: no worker result ({exc}); see the logs beside it') from None
