#!/usr/bin/env python3
"""A picture of what docs/foxglove_layout.json shows, rendered from a recorded bag.

    .venv/bin/python scripts/render_layout.py BAG OUT.png [--at S]

Foxglove's app cannot run here (no browser build can be fetched), so this draws the layout's
panels from the same bag with matplotlib, as the project draws its other pictures:
- the 3-D panel: the robot's links from /tf and /tf_static (base_link -> turret -> boom ->
  stick -> bucket -> bucket_tip), both scans in their frames, and /visualization/markers (the
  perceived truck, the bed, the dump goal, the planned and executed paths);
- the left stereo image;
- the tracking error (/control/status) and the payload (/sim/payload) against sim time.
`--at S` picks the moment [s of sim time after the bag's first /clock]; default: halfway
through the first executed plan. Every input is read from the bag through excavator_bags.
"""
import argparse
import bisect
from pathlib import Path
import sys
from typing import Dict, List, Tuple

from excavator_bags.bagio import BagError, open_bag
import numpy as np

CHAIN = ('base_link', 'turret', 'boom', 'stick', 'bucket', 'bucket_tip')
CUBE, SPHERE, CYLINDER, LINE_STRIP, ARROW = 1, 2, 3, 4, 0


def _matrix(t) -> np.ndarray:
    q, p = t.rotation, t.translation
    x, y, z, w = q.x, q.y, q.z, q.w
    m = np.eye(4)
    m[:3, :3] = [[1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
                 [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
                 [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)]]
    m[:3, 3] = [p.x, p.y, p.z]
    return m


def _pose_matrix(pose) -> np.ndarray:
    class T:
        rotation, translation = pose.orientation, pose.position
    return _matrix(T)


def _stamp(h) -> float:
    return h.stamp.sec + h.stamp.nanosec * 1e-9


def read(bag_path: Path):
    """Everything the panels need, as plain Python, in sim time."""
    out = {'tf': [], 'static': {}, 'scans': {}, 'markers': [], 'image': [], 'status': [],
           'payload': [], 't0': None}
    wanted = ['/tf', '/tf_static', '/scan/upper', '/scan/lower', '/visualization/markers',
              '/stereo/left/image_raw', '/control/status', '/sim/payload', '/clock']
    with open_bag(bag_path) as bag:
        have = [t for t in wanted if t in bag.topics]
        missing = sorted(set(wanted) - set(have) - {'/clock'})
        if missing:
            print(f'render_layout: {bag_path} lacks {", ".join(missing)}; those panels stay '
                  'empty', file=sys.stderr)
        for raw in bag.messages(have):
            msg = bag.deserialize(raw)
            topic = raw.topic
            if topic == '/clock':
                if out['t0'] is None:
                    out['t0'] = msg.clock.sec + msg.clock.nanosec * 1e-9
            elif topic == '/tf_static':
                for tr in msg.transforms:
                    out['static'][tr.child_frame_id] = (tr.header.frame_id, _matrix(tr.transform))
            elif topic == '/tf':
                for tr in msg.transforms:
                    out['tf'].append((_stamp(tr.header), tr.header.frame_id, tr.child_frame_id,
                                      _matrix(tr.transform)))
            elif topic.startswith('/scan/'):
                out['scans'].setdefault(msg.header.frame_id, []).append(
                    (_stamp(msg.header), msg.angle_min, msg.angle_increment,
                     np.asarray(msg.ranges, dtype=float), msg.range_max))
            elif topic == '/visualization/markers':  # latched: stamped by the bag's clock
                out['markers'].append((raw.timestamp * 1e-9, msg.markers))
            elif topic == '/stereo/left/image_raw':
                out['image'].append((_stamp(msg.header), msg.height, msg.width,
                                     bytes(msg.data)))
            elif topic == '/control/status':
                out['status'].append((_stamp(msg.header), msg.state,
                                      np.linalg.norm(np.asarray(msg.tracking_error)[:3])))
            elif topic == '/sim/payload':
                out['payload'].append((_stamp(msg.header), msg.in_bucket, msg.in_truck,
                                       msg.spilled))
    return out


def frames_at(data, t: float) -> Dict[str, np.ndarray]:
    """Each frame in base_link at sim time t: the newest /tf at or before t, and /tf_static."""
    parent: Dict[str, Tuple[str, np.ndarray]] = dict(data['static'])
    for stamp, frame, child, m in data['tf']:
        if stamp <= t:
            parent[child] = (frame, m)
    resolved = {'base_link': np.eye(4)}

    def pose(name, depth=0):
        if name in resolved:
            return resolved[name]
        if name not in parent or depth > 20:
            return None
        up = pose(parent[name][0], depth + 1)
        if up is None:
            return None
        resolved[name] = up @ parent[name][1]
        return resolved[name]
    for name in list(parent):
        pose(name)
    return resolved


def _box_edges(m: np.ndarray, scale) -> List[np.ndarray]:
    sx, sy, sz = scale.x / 2, scale.y / 2, scale.z / 2
    c = np.array([[x, y, z, 1.0] for x in (-sx, sx) for y in (-sy, sy) for z in (-sz, sz)])
    w = (m @ c.T).T[:, :3]
    pairs = [(0, 1), (0, 2), (0, 4), (1, 3), (1, 5), (2, 3), (2, 6), (3, 7), (4, 5), (4, 6),
             (5, 7), (6, 7)]
    return [w[[a, b]] for a, b in pairs]


def render(data, out: Path, at: float = None) -> Path:
    import matplotlib
    matplotlib.use('Agg')
    import matplotlib.pyplot as plt
    t0 = data['t0'] or 0.0
    if at is None:
        runs = [s for s in data['status'] if s[1] == 'executing']
        at = (runs[0][0] + 0.5 * (runs[min(len(runs) - 1, 40)][0] - runs[0][0])) if runs \
            else (data['tf'][len(data['tf']) // 2][0] if data['tf'] else t0)
    else:
        at = t0 + at
    frames = frames_at(data, at)
    fig = plt.figure(figsize=(15, 8.4))
    grid = fig.add_gridspec(3, 2, width_ratios=[1.6, 1.0])
    ax3 = fig.add_subplot(grid[:, 0], projection='3d')
    # The robot: the chain of frames as a thick line.
    chain = [frames[f][:3, 3] for f in CHAIN if f in frames]
    if chain:
        c = np.array(chain)
        ax3.plot(c[:, 0], c[:, 1], c[:, 2], '-o', color='0.2', lw=5, ms=5, label='robot (/tf)')
    # The scans in their frames, the ones nearest the moment.
    for frame, scans in data['scans'].items():
        if frame not in frames or not scans:
            continue
        times = [s[0] for s in scans]
        st = scans[max(0, bisect.bisect_right(times, at) - 1)]
        _, a0, da, r, rmax = st
        ok = np.isfinite(r) & (r < rmax * 0.99)
        ang = a0 + da * np.arange(r.size)
        local = np.column_stack([r * np.cos(ang), r * np.sin(ang), np.zeros_like(r),
                                 np.ones_like(r)])[ok]
        w = (frames[frame] @ local.T).T
        ax3.scatter(w[:, 0], w[:, 1], w[:, 2], s=1, label=f'scan {frame}')
    # The marker array published last at or before the moment (each array has every layer).
    times = [m[0] for m in data['markers']]
    k = bisect.bisect_right(times, at) - 1
    markers = data['markers'][k][1] if k >= 0 else []
    for mk in markers:
        color = (mk.color.r, mk.color.g, mk.color.b)
        if mk.type == CUBE:
            for e in _box_edges(_pose_matrix(mk.pose), mk.scale):
                ax3.plot(e[:, 0], e[:, 1], e[:, 2], color=color, lw=0.8)
        elif mk.type in (LINE_STRIP, ARROW) and mk.points:
            p = np.array([[q.x, q.y, q.z] for q in mk.points])
            ax3.plot(p[:, 0], p[:, 1], p[:, 2], color=color, lw=2.5 if mk.ns != 'bed' else 1.5,
                     label=mk.ns if mk.ns in ('planned_path', 'executed_path') else None)
        elif mk.type == SPHERE:
            ax3.scatter([mk.pose.position.x], [mk.pose.position.y], [mk.pose.position.z],
                        color=color, s=60, label='dump goal')
    ax3.set(xlabel='x [m]', ylabel='y [m]', zlabel='z [m]', xlim=(-4, 9), ylim=(-3, 10),
            zlim=(0, 8), title=f'3-D (base_link), t = {at - t0:.1f} s')
    ax3.view_init(elev=28, azim=-125)
    ax3.legend(loc='upper left', fontsize=8)
    # The left stereo image nearest the moment.
    axi = fig.add_subplot(grid[0, 1])
    if data['image']:
        times = [i[0] for i in data['image']]
        _, h, w, raw = data['image'][max(0, bisect.bisect_right(times, at) - 1)]
        axi.imshow(np.frombuffer(raw, dtype=np.uint8).reshape(h, w, 3))
    axi.set(title='/stereo/left/image_raw', xticks=[], yticks=[])
    axt = fig.add_subplot(grid[1, 1])
    if data['status']:
        s = np.array([(x[0] - t0, x[2] * 100.0) for x in data['status']])
        axt.plot(s[:, 0], s[:, 1], color='tab:red')
    axt.axvline(at - t0, color='0.5', lw=0.8)
    axt.set(ylabel='pivot error [cm]', title='/control/status tracking_error')
    axt.grid(alpha=0.3)
    axp = fig.add_subplot(grid[2, 1])
    if data['payload']:
        p = np.array([(x[0] - t0, x[1], x[2], x[3]) for x in data['payload']])
        for col, name in ((1, 'in bucket'), (2, 'in truck'), (3, 'spilled')):
            axp.plot(p[:, 0], p[:, col], label=name)
        axp.legend(fontsize=8)
    axp.axvline(at - t0, color='0.5', lw=0.8)
    axp.set(xlabel='sim time [s]', ylabel='particles', title='/sim/payload')
    axp.grid(alpha=0.3)
    fig.suptitle("The panels of docs/foxglove_layout.json, drawn from the main job's bag")
    fig.tight_layout()
    fig.savefig(out, dpi=90)
    plt.close(fig)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('bag', type=Path)
    ap.add_argument('out', type=Path)
    ap.add_argument('--at', type=float, default=None, help='[s] of sim time from the start')
    ns = ap.parse_args(argv)
    try:
        data = read(ns.bag)
    except BagError as exc:
        print(f'render_layout: {exc}', file=sys.stderr)
        return 2
    if not data['tf']:
        print(f'render_layout: {ns.bag} has no /tf: record the main job with the state '
              'publisher running (scripts/run_demo.sh does)', file=sys.stderr)
        return 2
    print(render(data, ns.out, ns.at))
    return 0


if __name__ == '__main__':
    sys.exit(main())
