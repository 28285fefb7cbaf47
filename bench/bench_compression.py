#!/usr/bin/env python3
"""Compressed stereo images: bytes a pair and coding time, against the raw rgb8 pair.

    python bench/bench_compression.py [--pairs N]

Renders N stereo pairs (640x480 rgb8, the simulator's StereoRig offscreen, MUJOCO_GL=egl)
of the scene at poses of a load (the swing from 0 to 1.4 rad, the truck beside the machine
in view), then codes each image with excavator_common.images as mujoco_stereo does for
stereo/{side}/image_raw/compressed: PNG at levels 1, 3, 6 and 9 (lossless), JPEG at qualities
95, 90 and 75. Per format: the bytes a pair (median), the ratio to raw, the MB a second at
the camera's 10 Hz, the encode and decode time a pair (median, one thread, wall time, this
process), and for JPEG the pixels' error (mean absolute, max). PNG's decoded pixels are
checked to equal the raw ones. Prints a markdown table.
"""
import argparse
import math
import os
import platform
import time

os.environ.setdefault('MUJOCO_GL', 'egl')

from excavator_common import images  # noqa: E402
from excavator_sim.scene import Scene, SceneConfig  # noqa: E402
from excavator_sim.sensors import StereoRig  # noqa: E402
import numpy as np  # noqa: E402

FORMATS = [('png', {'png_level': 1}), ('png', {'png_level': 3}), ('png', {'png_level': 6}),
           ('png', {'png_level': 9}), ('jpeg', {'jpeg_quality': 95}),
           ('jpeg', {'jpeg_quality': 90}), ('jpeg', {'jpeg_quality': 75})]
RATE = 10.0    # Hz: the camera's rate in sim time


def render(n: int):
    scene = Scene(SceneConfig(n_particles=0, settle_time=0.0))
    rig = StereoRig(scene.model, 640, 480)
    scene.set_truck_pose(1.0, 6.0, 0.0)
    pairs = []
    try:
        for k in range(n):
            swing = 1.4 * k / max(1, n - 1)
            scene.data.qpos[scene.qadr] = [swing, -0.6, 1.5, 2.2]
            pairs.append(rig.render(scene.data))
    finally:
        rig.close()
    return pairs


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--pairs', type=int, default=20)
    ns = ap.parse_args()
    pairs = render(ns.pairs)
    raw = sum(im.nbytes for im in pairs[0])
    print(f'{ns.pairs} pairs of 640x480 rgb8, {platform.processor() or platform.machine()}, '
          f'{os.cpu_count()} cores; raw {raw / 1e6:.2f} MB a pair, '
          f'{raw * RATE / 1e6:.1f} MB/s at {RATE:.0f} Hz\n')
    print('| format | bytes a pair | raw / this | MB/s at 10 Hz | encode a pair [ms] | '
          'decode a pair [ms] | pixel error (mean, max) |')
    print('|---|---:|---:|---:|---:|---:|---|')
    for fmt, opts in FORMATS:
        sizes, enc, dec, mae, worst = [], [], [], [], 0
        for pair in pairs:
            t0 = time.perf_counter()
            coded = [images.encode(im, fmt, **opts) for im in pair]
            t1 = time.perf_counter()
            back = [images.decode(f, d)[0] for f, d in coded]
            t2 = time.perf_counter()
            sizes.append(sum(len(d) for _, d in coded))
            enc.append(t1 - t0)
            dec.append(t2 - t1)
            for a, b in zip(pair, back):
                err = np.abs(a.astype(np.int16) - b.astype(np.int16))
                mae.append(float(err.mean()))
                worst = max(worst, int(err.max()))
        if fmt == 'png':
            assert worst == 0, 'PNG must be lossless'
        size = float(np.median(sizes))
        name = f'{fmt} ' + ', '.join(f'{k.split("_")[1]} {v}' for k, v in opts.items())
        err = 'lossless (equal)' if fmt == 'png' else f'{np.mean(mae):.2f}, {worst}'
        print(f'| {name} | {size / 1e3:.0f} kB | {raw / size:.1f} | {size * RATE / 1e6:.2f} | '
              f'{1e3 * float(np.median(enc)):.1f} | {1e3 * float(np.median(dec)):.1f} | {err} |')
    if not math.isfinite(raw):
        raise SystemExit(1)


if __name__ == '__main__':
    main()
