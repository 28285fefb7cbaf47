"""The on-board weighing's accuracy on a recorded whole-truck run (no ROS graph).

    source scripts/env.sh
    scripts/run_demo.sh --whole-truck --out /tmp/wt        # records /tmp/wt/bag (all topics)
    python bench/eval_weighing.py /tmp/wt/bag

Each load swing in the bag (the turret turning faster than --min-swing [rad/s] with more
than --min-load [kg] in the bucket by /sim/soil, for at least --min-span [s]) is weighed from
/joint_states alone with excavator_control.weighing.PayloadWeigher, with the load's centre
fitted and, as the peer, with a mass-only fit at the cavity's centre. Each is compared with
/sim/soil's bucket mass over the same swing (ground truth, used here only to find the swings
and to judge). Prints a row a swing and the errors' summary.
"""
import argparse
import math
import statistics

from excavator_bags.bagio import open_bag
from excavator_control.weighing import PayloadWeigher
from excavator_description.kinematics import ExcavatorKinematics, JOINT_NAMES
import numpy as np


def _stamp(s) -> float:
    return s.sec + 1e-9 * s.nanosec


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('bag')
    ap.add_argument('--min-swing', type=float, default=0.15, help='[rad/s]')
    ap.add_argument('--min-load', type=float, default=300.0, help='[kg]')
    ap.add_argument('--min-span', type=float, default=1.5, help='[s]')
    a = ap.parse_args()
    bag = open_bag(a.bag)
    rows, soil = [], []
    for bm in bag.messages(['/joint_states', '/sim/soil']):
        m = bag.deserialize(bm)
        t = _stamp(m.header.stamp)
        if bm.topic == '/sim/soil':
            soil.append((t, m.bucket_kg))
            continue
        names = list(m.name)
        if not all(n in names for n in JOINT_NAMES) or len(m.effort) != len(names):
            continue
        i = [names.index(n) for n in JOINT_NAMES]
        rows.append([t] + [m.position[k] for k in i] + [m.velocity[k] for k in i]
                    + [m.effort[k] for k in i])
    if not rows or not soil:
        raise SystemExit(f'{a.bag}: needs /joint_states with efforts and /sim/soil (a '
                         'whole-truck run recorded by run_demo.sh --whole-truck)')
    j, s = np.asarray(rows), np.asarray(soil)
    t = j[:, 0]
    bucket = np.interp(t, s[:, 0], s[:, 1])
    loaded = (np.abs(j[:, 5]) > a.min_swing) & (bucket > a.min_load)
    idx = np.flatnonzero(loaded)
    kin = ExcavatorKinematics()
    both = PayloadWeigher(kin)
    only = PayloadWeigher(kin, max_offset=1e-9)   # the centre's fit refused: mass only
    errs, errs_only = [], []
    print(f'{"t [s]":>8} {"truth [kg]":>10} {"weighed":>8} {"err %":>6} {"centre dx, dz [m]":>18} '
          f'{"mass only":>9} {"err %":>6}')
    for seg in np.split(idx, np.flatnonzero(np.diff(idx) > 3) + 1):
        if len(seg) < 2 or t[seg[-1]] - t[seg[0]] < a.min_span:
            continue
        for w in (both, only):
            w.reset()
            for k in range(seg[0], seg[-1] + 1):
                w.add(t[k], j[k, 1:5], j[k, 5:9], j[k, 9:13])
        e, e_only = both.estimate(), only.estimate()
        if e is None or e_only is None:
            continue
        truth = float(bucket[seg].mean())
        err = 100.0 * (e.mass_kg / truth - 1.0)
        err_only = 100.0 * (e_only.mass_kg / truth - 1.0)
        errs.append(err)
        errs_only.append(err_only)
        print(f'{t[seg[0]]:8.1f} {truth:10.0f} {e.mass_kg:8.0f} {err:+6.1f} '
              f'{e.offset[0]:+8.2f}, {e.offset[1]:+.2f} {e_only.mass_kg:9.0f} {err_only:+6.1f}')
    if not errs:
        raise SystemExit('no load swing found')

    def summary(v):
        return (f'median {statistics.median(v):+.1f} %, worst {max(v, key=abs):+.1f} %, '
                f'RMS {math.sqrt(sum(x * x for x in v) / len(v)):.1f} %')
    print(f'{len(errs)} swings. Mass and centre: {summary(errs)}. Mass only: '
          f'{summary(errs_only)}.')


if __name__ == '__main__':
    main()
