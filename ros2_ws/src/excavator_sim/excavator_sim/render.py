"""render_gif: a GIF of a run from the scene's overview camera (offscreen MuJoCo, no rclpy).

    render_gif STATES.npz OUT.gif [--fps 5] [--camera overview] [--width 480] [--height 360]

STATES.npz holds `states`, an (N, K) array of Scene.state_vector rows, as the load runner
records them from mujoco_sim/state. The simulator's package does the rendering, because it owns
the scene; the bringup writes the states and calls this.
"""
import argparse
from pathlib import Path
import sys
from typing import List, Optional

import numpy as np

from .scene import Scene, scene_for_state, SceneConfig, split_soil, state_layout
from .sensors import upload_hfields_to


def write_gif(path: Path, states: List[np.ndarray], n_particles: int, fps: float = 5.0,
              width: int = 480, height: int = 360, camera: str = 'overview',
              obstacle_slots: Optional[int] = None) -> Path:
    """Render state vectors (see Scene.state_vector) from a scene camera into a GIF.

    obstacle_slots: as many as the states hold (default: the first state's, state_layout; a
    state from before the obstacles holds none).
    """
    import mujoco
    from PIL import Image
    if obstacle_slots is None:
        obstacle_slots = state_layout(states[0])[1] if len(states) else 0
    if len(states) and split_soil(states[0])[1] is not None:
        scene = scene_for_state(states[0])
    else:
        scene = Scene(SceneConfig(n_particles=n_particles, max_obstacles=obstacle_slots,
                                  settle_time=0.0))
    renderer = mujoco.Renderer(scene.model, height=height, width=width)
    frames = []
    shown = -1
    try:
        for state in states:
            scene.apply_state_vector(state)
            if scene.soil is not None and scene.soil.version != shown:
                upload_hfields_to(renderer, scene.model)
                shown = scene.soil.version
            renderer.update_scene(scene.data, camera=camera)
            frames.append(Image.fromarray(renderer.render()).convert(
                'P', palette=Image.ADAPTIVE, colors=128))
    finally:
        renderer.close()
    if not frames:
        raise ValueError('no frames to write')
    frames[0].save(path, save_all=True, append_images=frames[1:], loop=0,
                   duration=int(1000 / fps), optimize=True)
    return path


def n_particles_of(state: np.ndarray) -> int:
    """Particles in a state vector: time, 4 joints and 3 a particle, the truck's pose (7), then
    the obstacle slots if any (scene.state_layout)."""
    return state_layout(state)[0]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('states', type=Path, help='.npz with an (N, K) array `states`')
    ap.add_argument('out', type=Path, help='the GIF to write')
    ap.add_argument('--fps', type=float, default=5.0)
    ap.add_argument('--camera', default='overview')
    ap.add_argument('--width', type=int, default=480)
    ap.add_argument('--height', type=int, default=360)
    ns = ap.parse_args(argv)
    try:
        states = np.load(ns.states)['states']
    except (OSError, KeyError, ValueError) as exc:
        print(f'render_gif: cannot read states from {ns.states}: {exc}', file=sys.stderr)
        return 2
    if states.ndim != 2 or not len(states):
        print(f'render_gif: {ns.states} holds no state rows', file=sys.stderr)
        return 2
    write_gif(ns.out, list(states), n_particles_of(states[0]), fps=ns.fps, width=ns.width,
              height=ns.height, camera=ns.camera)
    return 0


if __name__ == '__main__':
    sys.exit(main())
