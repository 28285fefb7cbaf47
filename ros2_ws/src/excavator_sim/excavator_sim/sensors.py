"""Simulated sensors on a MuJoCo scene (no rclpy): planar lasers and a stereo pair."""
from dataclasses import dataclass
import math
from typing import Optional, Tuple

import mujoco
import numpy as np


@dataclass
class LaserConfig:
    """A Hokuyo UTM-30LX-like planar scanner. Angles in rad, distances in m."""

    angle_min: float = math.radians(-135.0)
    angle_max: float = math.radians(135.0)
    angle_increment: float = math.radians(0.25)
    range_min: float = 0.1
    range_max: float = 30.0
    noise_std: float = 0.01      # [m] Gaussian range noise
    rate: float = 40.0           # [Hz] of sim time

    @property
    def n_beams(self) -> int:
        return int(round((self.angle_max - self.angle_min) / self.angle_increment)) + 1


SURFACE_GROUP = 2   # geom group of the height fields (soil_sim.py): visible, left out of rays


class PlanarLaser:
    """Casts one scan from a site of the model with mj_multiRay.

    The site's x axis is the 0-angle beam and its z axis the scan plane's normal, so a site
    aligned with the turret scans parallel to the ground. The turret (the laser's own mount) is
    excluded; everything else, the arm, the truck, the payload and the obstacles included,
    returns echoes (every geom group; a free obstacle slot lies under the ground).
    """

    def __init__(self, model: mujoco.MjModel, site: str, config: Optional[LaserConfig] = None,
                 exclude_body: str = 'turret', seed: int = 0):
        self.model = model
        self.config = config or LaserConfig()
        self.site_id = model.site(site).id
        self.exclude = model.body(exclude_body).id if exclude_body else -1
        n = self.config.n_beams
        angles = self.config.angle_min + np.arange(n) * self.config.angle_increment
        self.local_dirs = np.stack([np.cos(angles), np.sin(angles), np.zeros(n)], axis=1)
        self._geomid = np.zeros(n, dtype=np.int32)
        self._dist = np.zeros(n, dtype=np.float64)
        self._rng = np.random.default_rng(seed)
        # Height fields (the soil) answered by `surfaces` instead of mj_multiRay, which casts a
        # ray against every prism of a field (35 ms a scan over the pile, against 1.4 ms):
        # surfaces(origin, dirs, range_max) -> (N,) distances (inf: no hit); their geoms are
        # in geom group SURFACE_GROUP, which the rays then leave out.
        self.surfaces = None
        self._groups = None

    def scan(self, data: mujoco.MjData) -> np.ndarray:
        """Return ranges [m] as float32; +inf where nothing is within range_max (REP-117)."""
        cfg = self.config
        rot = data.site_xmat[self.site_id].reshape(3, 3)
        origin = data.site_xpos[self.site_id].copy()
        dirs3 = self.local_dirs @ rot.T
        dirs = dirs3.reshape(-1)
        groups = None
        if self.surfaces is not None:
            if self._groups is None:
                self._groups = np.ones(6, dtype=np.uint8)
                self._groups[SURFACE_GROUP] = 0
            groups = self._groups
        mujoco.mj_multiRay(self.model, data, origin, dirs, groups, 1, self.exclude,
                           self._geomid, self._dist, None, cfg.n_beams, cfg.range_max)
        ranges = self._dist.copy()
        hit = self._geomid >= 0
        if self.surfaces is not None:
            soil = self.surfaces(origin, dirs3, cfg.range_max)
            closer = soil < np.where(hit, ranges, np.inf)
            ranges[closer] = soil[closer]
            hit = hit | closer
        if cfg.noise_std > 0.0:
            ranges[hit] += self._rng.normal(0.0, cfg.noise_std, int(hit.sum()))
        ranges[~hit] = np.inf
        ranges[hit & (ranges > cfg.range_max)] = np.inf
        ranges[hit & (ranges < cfg.range_min)] = -np.inf  # too close to measure (REP-117)
        return ranges.astype(np.float32)


def upload_hfields_to(renderer: mujoco.Renderer, model: mujoco.MjModel) -> None:
    """Send the model's height fields to a Renderer's GPU context (after they changed).

    mujoco.Renderer keeps its MjrContext private; mjr_uploadHField needs it, current.
    """
    renderer._gl_context.make_current()
    for i in range(model.nhfield):
        mujoco.mjr_uploadHField(model, renderer._mjr_context, i)


@dataclass
class CameraModel:
    """A rectified pinhole camera: intrinsics [px] and size."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def k(self) -> np.ndarray:
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])


class StereoRig:
    """Offscreen renders of the model's left and right cameras (MUJOCO_GL=egl headless)."""

    def __init__(self, model: mujoco.MjModel, width: int = 640, height: int = 480,
                 left: str = 'stereo_left', right: str = 'stereo_right',
                 shadows: bool = False, renderer: Optional[mujoco.Renderer] = None):
        self.model = model
        # Shadow maps cost 100 ms of the 160 ms a pair takes here, and cameras with an
        # exposure control see little of them on a bright site.
        self.shadows = shadows
        self.left_id = model.camera(left).id
        self.right_id = model.camera(right).id
        fovy = math.radians(model.cam_fovy[self.left_id])
        if abs(model.cam_fovy[self.right_id] - model.cam_fovy[self.left_id]) > 1e-9:
            raise ValueError('the stereo cameras must have the same field of view')
        fy = 0.5 * height / math.tan(0.5 * fovy)
        # OpenGL puts the optical axis at the image centre, between pixels when the size is
        # even; ROS pixel centres are integers, hence the -0.5.
        self.camera = CameraModel(width, height, fy, fy, (width - 1) / 2.0, (height - 1) / 2.0)
        self.baseline = float(np.linalg.norm(model.cam_pos[self.left_id]
                                             - model.cam_pos[self.right_id]))
        # Another rig's renderer may be shared (one GL context for both pairs; same size).
        self._owns_renderer = renderer is None
        self.renderer = renderer or mujoco.Renderer(model, height=height, width=width)

    def render(self, data: mujoco.MjData, upload_hfields: bool = False
               ) -> Tuple[np.ndarray, np.ndarray]:
        """Render both cameras; return (left, right) RGB uint8 arrays (H, W, 3).

        upload_hfields: the model's height fields changed (the soil): send them to the GPU
        first (the renderer keeps its own copy of their meshes).
        """
        if upload_hfields:
            upload_hfields_to(self.renderer, self.model)
        images = []
        for cam in (self.left_id, self.right_id):
            self.renderer.update_scene(data, camera=cam)
            self.renderer.scene.flags[mujoco.mjtRndFlag.mjRND_SHADOW] = self.shadows
            images.append(self.renderer.render().copy())
        return images[0], images[1]

    def camera_pose(self, data: mujoco.MjData,
                    which: str = 'left') -> Tuple[np.ndarray, np.ndarray]:
        """Return the optical frame (x right, y down, z forward) of a camera in the world.

        MuJoCo's camera frame has x right, y up and looks along -z; the optical frame of ROS
        (REP-103 camera convention) flips y and z.
        """
        cam = self.left_id if which == 'left' else self.right_id
        rot = data.cam_xmat[cam].reshape(3, 3) @ np.diag([1.0, -1.0, -1.0])
        return data.cam_xpos[cam].copy(), rot

    def close(self) -> None:
        if self._owns_renderer:
            self.renderer.close()
