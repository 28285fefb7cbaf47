"""Whole trucks against random truck and pile poses: the poses, and the report over the runs.

    evaluate_trucks poses --n N [--seed S]     one line a truck: i truck_x truck_y truck_yaw
                                               pile_x pile_y ([m], [rad]; the seed on stderr)
    evaluate_trucks report --out DIR --n N [--seed S]
                                               evaluation.md and evaluation.json from
                                               DIR/truck_<i>/summary.json (run_demo.sh's)

scripts/evaluate.sh runs it: for each pose, `run_demo.sh --whole-truck --truck ... --pile ...`,
a graph of its own (the pile's place is the simulator's parameter and the dig zones are set from
it at start: a reset restores the pile where it was), then the report. No rclpy here.

The truck is drawn as for single loads (evaluate.random_truck: its centre 5 to 7 m to either
side, -1 to 2.5 m along the machine, yaw within +-20 deg). The pile stands in front, on the side
away from the truck: its centre PILE_RADIUS from the swing axis at PILE_BEARING off the
machine's forward axis, and its foot at least PILE_CLEARANCE from the truck's footprint (drawn
again if not).
"""
import argparse
import json
import math
from pathlib import Path
import statistics
import sys
from typing import List, Optional, Sequence, Tuple

import numpy as np

from .evaluate import random_truck
from .metrics import summarize

PILE_RADIUS = (7.4, 7.9)       # [m] of the pile's centre from the swing axis (run_demo.sh: 7.65)
PILE_BEARING = (5.0, 15.0)     # [deg] off the forward axis, away from the truck's side (11)
PILE_CLEARANCE = 0.5           # [m] from the pile's foot to the truck's footprint, at least
PILE_FOOT = 3.6                # [m] the radius of the pile's foot (excavator_sim.soil.make_pile:
#                                45 t at 1600 kg/m^3, 1.8 m high, 30 deg slopes: 3.59 m)
TRUCK_FOOTPRINT = ((-2.65, 4.05), (-1.2, 1.2))  # [m] in the truck frame (excavator_sim.scene)

Pose = Tuple[Tuple[float, float, float], Tuple[float, float]]


def _disc_meets_rect(cx: float, cy: float, r: float, xr, yr) -> bool:
    dx = cx - min(max(cx, xr[0]), xr[1])
    dy = cy - min(max(cy, yr[0]), yr[1])
    return dx * dx + dy * dy < r * r


def pile_clear_of_truck(pile: Sequence[float], truck: Sequence[float],
                        margin: float = PILE_CLEARANCE) -> bool:
    """Whether the pile's foot (PILE_FOOT round its centre) stays margin [m] clear of the
    truck's footprint at truck (x, y, yaw)."""
    tx, ty, tyaw = truck
    c, s = math.cos(tyaw), math.sin(tyaw)
    dx, dy = pile[0] - tx, pile[1] - ty
    return not _disc_meets_rect(c * dx + s * dy, -s * dx + c * dy, PILE_FOOT + margin,
                                *TRUCK_FOOTPRINT)


def draw_poses(n: int, seed: int, tries: int = 100) -> List[Pose]:
    """n (truck, pile) poses from seed; the same seed gives the same poses."""
    rng = np.random.default_rng(seed)
    out: List[Pose] = []
    for i in range(n):
        for _ in range(tries):
            truck = random_truck(rng)
            side = 1.0 if truck[1] > 0.0 else -1.0
            r = float(rng.uniform(*PILE_RADIUS))
            bearing = -side * math.radians(float(rng.uniform(*PILE_BEARING)))
            pile = (r * math.cos(bearing), r * math.sin(bearing))
            if pile_clear_of_truck(pile, truck):
                out.append((truck, pile))
                break
        else:
            raise RuntimeError(f'no pile clear of truck {i} in {tries} draws (seed {seed})')
    return out


def read_truck(out: Path, i: int, pose: Pose) -> dict:
    """Truck i's row: its summary.json, or a row that says why there is none."""
    path = out / f'truck_{i}' / 'summary.json'
    row = {'truck': i, 'truck_pose': list(pose[0]), 'pile_xy': list(pose[1])}
    try:
        summary = json.loads(path.read_text())
    except (OSError, ValueError) as exc:
        row.update(result='ERROR', reasons=[f'no summary ({path}: {exc}); see '
                                            f'{path.parent / "logs"}'])
        return row
    row.update(summary)
    return row


def _num(v) -> float:
    return float(v) if isinstance(v, (int, float)) and math.isfinite(v) else math.nan


def _fmt(v, digits=1) -> str:
    return '-' if not math.isfinite(_num(v)) else f'{_num(v):.{digits}f}'


def criteria(row: dict, most_passes: int) -> dict:
    """The issue's criteria for one truck: name -> met (None: not measured)."""
    rated = _num(row.get('rated_payload_kg'))
    payload = _num(row.get('truck_payload_kg'))
    spilled, dug = _num(row.get('spilled_kg')), _num(row.get('dug_kg'))
    centre = _num(row.get('load_centre_offset_m'))

    def met(ok, known):
        return bool(ok) if known else None
    share = payload / rated if rated > 0 else math.nan
    return {
        'filled 95 to 105 %': met(0.95 <= share <= 1.05, math.isfinite(share)),
        f'at most {most_passes} passes': met(row.get('passes', math.inf) <= most_passes,
                                             'passes' in row),
        'spill at most 2 %': met(spilled <= 0.02 * dug, math.isfinite(spilled) and dug > 0),
        'centre within 0.3 m': met(centre <= 0.3, math.isfinite(centre)),
        'no contact': met(row.get('contacts') == 0, 'contacts' in row),
    }


def report(rows: List[dict], seed: int, nominal_kg: float = 1600.0) -> Tuple[str, dict]:
    """(Markdown, the JSON's content) over the trucks' rows."""
    rated = next((_num(r['rated_payload_kg']) for r in rows if 'rated_payload_kg' in r),
                 math.nan)
    most = math.ceil(rated / nominal_kg) + 1 if math.isfinite(rated) else 0
    ok = [r for r in rows if r.get('result') == 'SUCCESS']
    lines = [f'# Evaluation: {len(rows)} whole trucks, seed {seed}', '',
             f'Success: {len(ok)}/{len(rows)}. Each truck: `scripts/run_demo.sh --whole-truck '
             '--truck X Y YAW --pile X Y` (a graph of its own).', '',
             '| # | truck x, y [m], yaw [deg] | pile x, y [m] | result | passes | payload [% of '
             'rated] | spilled [% of dug] | centre [m] | cycle median [s] | t/h | fill median '
             '(min to max) | contacts | wall [s] |',
             '|---|---|---|---|---:|---:|---:|---:|---:|---:|---|---:|---:|']
    for r in rows:
        t, p = r['truck_pose'], r['pile_xy']
        ff = [f for f in r.get('fill_factors') or [] if math.isfinite(_num(f))]
        share = 100 * _num(r.get('truck_payload_kg')) / _num(r.get('rated_payload_kg', math.nan))
        spill = 100 * _num(r.get('spilled_kg')) / _num(r.get('dug_kg', math.nan))
        lines.append(
            f'| {r["truck"]} | {t[0]:.2f}, {t[1]:.2f}, {math.degrees(t[2]):.1f} | '
            f'{p[0]:.2f}, {p[1]:.2f} | {r.get("result", "ERROR")} | {r.get("passes", "-")} | '
            f'{_fmt(share)} | {_fmt(spill)} | {_fmt(r.get("load_centre_offset_m"), 2)} | '
            f'{_fmt(r.get("cycle_time_median_s"))} | {_fmt(r.get("productivity_t_per_h"), 0)} | '
            + (f'{statistics.median(ff):.2f} ({min(ff):.2f} to {max(ff):.2f})' if ff else '-')
            + f' | {r.get("contacts", "-")} | {_fmt(r.get("wall_time_s"), 0)} |')
    met = {}
    for r in rows:
        for name, v in criteria(r, most).items():
            met.setdefault(name, []).append(v)
    lines += ['', '| criterion | met | not met | not measured |', '|---|---:|---:|---:|']
    for name, vs in met.items():
        lines.append(f'| {name} | {sum(v is True for v in vs)} | {sum(v is False for v in vs)} '
                     f'| {sum(v is None for v in vs)} |')
    fills = [_num(f) for r in rows for f in r.get('fill_factors') or []]
    fills = [f for f in fills if math.isfinite(f)]
    lines += ['', '| figure | median | 5 % | 95 % | min | max | n |',
              '|---|---:|---:|---:|---:|---:|---:|']
    figures = {'fill factor per pass': fills}
    for key, name in (('cycle_time_median_s', 'cycle median per truck [s]'),
                      ('productivity_t_per_h', 'productivity [t/h, sim time]'),
                      ('load_centre_offset_m', 'load centre offset [m]'),
                      ('wall_time_s', 'wall time per truck [s]')):
        figures[name] = [_num(r.get(key)) for r in rows if math.isfinite(_num(r.get(key)))]
    for name, vs in figures.items():
        s = summarize(vs)
        lines.append(f'| {name} | {s["median"]:.2f} | {s["p5"]:.2f} | {s["p95"]:.2f} | '
                     f'{s["min"]:.2f} | {s["max"]:.2f} | {s["n"]} |')
    failures = [r for r in rows if r.get('result') != 'SUCCESS']
    if failures:
        lines += ['', '## Not successful', '']
        lines += [f'- truck {r["truck"]}: ' + '; '.join(r.get('reasons') or ['-'])
                  for r in failures]
    data = {'seed': seed, 'most_passes': most, 'trucks': rows,
            'criteria': {k: [v for v in vs] for k, vs in met.items()}}
    return '\n'.join(lines) + '\n', data


def main(argv: Optional[List[str]] = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('what', choices=('poses', 'report'))
    ap.add_argument('--n', type=int, default=10, help='number of trucks')
    ap.add_argument('--seed', type=int, required=True)
    ap.add_argument('--out', help='report: the folder with truck_<i>/summary.json')
    ns = ap.parse_args(argv)
    if ns.n < 1:
        ap.error(f'--n must be at least 1, got {ns.n}')
    poses = draw_poses(ns.n, ns.seed)
    if ns.what == 'poses':
        print(f'[evaluate] {ns.n} whole trucks, seed {ns.seed}', file=sys.stderr)
        for i, (t, p) in enumerate(poses):
            print(f'{i} {t[0]:.4f} {t[1]:.4f} {t[2]:.5f} {p[0]:.4f} {p[1]:.4f}')
        return 0
    if not ns.out:
        ap.error('report needs --out DIR')
    out = Path(ns.out)
    rows = [read_truck(out, i, pose) for i, pose in enumerate(poses)]
    text, data = report(rows, ns.seed)
    (out / 'evaluation.md').write_text(text)
    (out / 'evaluation.json').write_text(json.dumps(data, indent=1))
    print(text)
    return 1 if any(r.get('result') == 'ERROR' for r in rows) else 0


if __name__ == '__main__':
    sys.exit(main())
