"""Stereo pairs to a point cloud (no rclpy): OpenCV's SGBM, then the pinhole camera model.

The images are rectified pinhole images (GRAPH.md). The camera model comes from camera_info:
the left camera's P gives fx, fy, cx, cy; the right camera's P[3] = -fx * B gives the baseline B.
Depth is Z = fx * B / (d - (cx_left - cx_right)) for a disparity d [px]; X and Y follow from the
pixel's offset from the principal point. Points are in the left camera's optical frame (x right,
y down, z forward).

Why OpenCV: neither numpy nor open3d (the project's other dependencies) has a stereo matcher.
Semi-global matching (SGBM, Hirschmueller 2008) is what stereo pipelines in the field use. On
this project's 640x480 pairs it took about 21 ms (3-way mode) with 1/16 px disparities, where a
vectorised numpy SAD block matcher took about 410 ms with integer disparities that agreed with
SGBM within 1 px on only 70 % of the pixels (measured here; see the issue's note).

Pixels without texture (the black sky, flat paint) cannot be matched; SGBM still fills some of
them, so they are masked out by a local contrast test before reprojection.
"""
from dataclasses import dataclass
import math
from typing import List, Optional, Sequence, Tuple

import cv2
import numpy as np
import open3d as o3d

from .machine import MachineModel
from .truck import DepthView

ENCODINGS = {'rgb8': (3, 'rgb'), 'bgr8': (3, 'bgr'), 'rgba8': (4, 'rgb'), 'bgra8': (4, 'bgr'),
             'mono8': (1, 'mono')}


@dataclass
class StereoCamera:
    """A rectified stereo pair: image size [px], left intrinsics [px], baseline [m]."""

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    baseline: float
    cx_right: float

    def reproject(self, disparity: np.ndarray, mask: np.ndarray) -> np.ndarray:
        """Points (N, 3) [m] in the left optical frame for the pixels in mask."""
        v, u = np.nonzero(mask)
        d = disparity[v, u].astype(float) - (self.cx - self.cx_right)
        z = self.fx * self.baseline / d
        return np.column_stack([(u - self.cx) * z / self.fx, (v - self.cy) * z / self.fy, z])


def camera_from_info(left, right) -> Tuple[Optional[StereoCamera], str]:
    """StereoCamera from two sensor_msgs/CameraInfo-like objects (width, height, k, p).

    Returns (None, reason) when they are unusable or contradict each other.
    """
    try:
        kl, pl, pr = (np.asarray(left.k, float), np.asarray(left.p, float),
                      np.asarray(right.p, float))
        kr = np.asarray(right.k, float)
    except (TypeError, ValueError) as exc:
        return None, f'camera_info K or P is not numeric: {exc}'
    if kl.size != 9 or pl.size != 12 or pr.size != 12 or kr.size != 9:
        return None, (f'camera_info must have 9 values in K and 12 in P; got K {kl.size}/'
                      f'{kr.size}, P {pl.size}/{pr.size}')
    if not (np.all(np.isfinite(pl)) and np.all(np.isfinite(pr))):
        return None, 'camera_info P holds NaN or inf'
    if (left.width, left.height) != (right.width, right.height):
        return None, (f'left camera_info is {left.width}x{left.height} but right is '
                      f'{right.width}x{right.height}')
    if left.width <= 0 or left.height <= 0:
        return None, f'camera_info size {left.width}x{left.height} is empty'
    fx, fy, cx, cy = pl[0], pl[5], pl[2], pl[6]
    if fx <= 0.0 or fy <= 0.0:
        return None, f'left P has fx {fx}, fy {fy}; both must be > 0 [px]'
    if abs(pr[0] - fx) > 1e-6 * fx or abs(pr[5] - fy) > 1e-6 * fy or abs(pr[6] - cy) > 1e-3:
        return None, (f'the pair is not rectified: left P fx {fx}, fy {fy}, cy {cy}; right P fx '
                      f'{pr[0]}, fy {pr[5]}, cy {pr[6]}')
    baseline = -pr[3] / pr[0]
    if not baseline > 0.0:
        return None, (f'right P[3] = {pr[3]} gives a baseline of {baseline} m; it must be '
                      '-fx * B with B > 0')
    return StereoCamera(int(left.width), int(left.height), fx, fy, cx, cy, baseline,
                        pr[2]), 'ok'


def image_to_gray(encoding: str, width: int, height: int, step: int,
                  data) -> Tuple[Optional[np.ndarray], Optional[np.ndarray], str]:
    """(gray uint8 (H, W), rgb uint8 (H, W, 3), 'ok') of an Image's fields, or None and why."""
    if encoding not in ENCODINGS:
        return None, None, (f'image encoding {encoding!r} is not supported (use one of '
                            f'{", ".join(ENCODINGS)})')
    channels, order = ENCODINGS[encoding]
    if width <= 0 or height <= 0:
        return None, None, f'image size {width}x{height} is empty'
    if step < width * channels:
        return None, None, (f'image step {step} B is less than width {width} x {channels} '
                            f'channels of {encoding}')
    buf = np.frombuffer(data, dtype=np.uint8) if not isinstance(data, np.ndarray) else data
    if buf.size < step * height:
        return None, None, (f'image data has {buf.size} B, but {height} rows of {step} B need '
                            f'{step * height} B')
    rows = buf[:step * height].reshape(height, step)[:, :width * channels]
    img = rows.reshape(height, width, channels)
    if order == 'mono':
        gray = np.ascontiguousarray(img[:, :, 0])
        return gray, np.repeat(gray[:, :, None], 3, axis=2), 'ok'
    rgb = img[:, :, :3] if order == 'rgb' else img[:, :, 2::-1]
    rgb = np.ascontiguousarray(rgb)
    return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY), rgb, 'ok'


@dataclass
class MatcherConfig:
    """SGBM and masking parameters. Disparities in px."""

    num_disparities: int = 96         # multiple of 16; sets the nearest depth fx*B/num
    block_size: int = 5               # odd, matching window [px]
    uniqueness_ratio: int = 10        # [%]
    speckle_window: int = 100         # [px] regions smaller than this are speckles
    speckle_range: int = 2            # [px] disparity change within a region
    min_contrast: float = 0.5         # mean |d grey / dx| [levels/px] in a 7x7 window below
    # which a pixel counts as textureless
    sky_level: int = 3                # grey level at or below which a pixel is sky
    sky_band: int = 6                 # [px] rows below the sky that are not used
    min_depth: float = 1.0            # [m]
    max_depth: float = 16.0           # [m] (the truck is within 8 m of the swing axis)
    threads: int = 1                  # OpenCV threads (0: OpenCV's default)


class StereoMatcher:
    """Disparity by SGBM (OpenCV, 3-way mode) and the mask of trustworthy pixels."""

    def __init__(self, config: Optional[MatcherConfig] = None):
        self.cfg = config or MatcherConfig()
        c = self.cfg
        if c.num_disparities <= 0 or c.num_disparities % 16:
            raise ValueError(f'num_disparities must be a positive multiple of 16, got '
                             f'{c.num_disparities}')
        if c.block_size < 1 or c.block_size % 2 == 0:
            raise ValueError(f'block_size must be odd and >= 1, got {c.block_size}')
        if c.threads >= 0:
            cv2.setNumThreads(c.threads)
        b = c.block_size
        self.sgbm = cv2.StereoSGBM_create(
            minDisparity=0, numDisparities=c.num_disparities, blockSize=b, P1=8 * b * b,
            P2=32 * b * b, disp12MaxDiff=1, uniquenessRatio=c.uniqueness_ratio,
            speckleWindowSize=c.speckle_window, speckleRange=c.speckle_range,
            mode=cv2.STEREO_SGBM_MODE_SGBM_3WAY)

    def disparity(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """Disparity [px] (float32, (H, W)); <= 0 where SGBM found no match."""
        return self.sgbm.compute(left, right).astype(np.float32) / 16.0

    def textured(self, gray: np.ndarray) -> np.ndarray:
        """Pixels with enough contrast along the rows (the epipolar lines) to be matched.

        Only x-gradients count: a horizontal edge has contrast but tells SGBM nothing about
        disparity. The black sky (grey level <= sky_level) and a band of sky_band rows below
        it are left out as well: there SGBM matches the far edge of the ground against the sky
        and puts points near the camera's height, where the top of the truck could be.
        """
        c = self.cfg
        gx = cv2.Sobel(gray, cv2.CV_32F, 1, 0, ksize=3) / 8.0
        ok = cv2.blur(np.abs(gx), (7, 7)) > c.min_contrast
        if c.sky_band > 0:
            sky = (gray <= c.sky_level).astype(np.uint8)
            band = cv2.dilate(sky, np.ones((2 * c.sky_band + 1, 1), np.uint8))
            ok &= band == 0
        return ok

    def points(self, left: np.ndarray, right: np.ndarray, cam: StereoCamera,
               exclude_left: Optional[np.ndarray] = None,
               exclude_right: Optional[np.ndarray] = None) -> Tuple[np.ndarray, np.ndarray]:
        """(points (N, 3) in the left optical frame [m], their pixels (N, 2) as v, u).

        exclude_left / exclude_right: pixels (H, W) not to use, e.g. the machine's own arm in
        each image; a left pixel is also dropped when its match in the right image is excluded
        (there the right camera sees the arm, not what the left one sees).
        """
        disp = self.disparity(left, right)
        c = self.cfg
        d_min = cam.fx * cam.baseline / c.max_depth + (cam.cx - cam.cx_right)
        d_max = cam.fx * cam.baseline / c.min_depth + (cam.cx - cam.cx_right)
        mask = (disp > max(d_min, 0.5)) & (disp < d_max) & self.textured(left)
        if exclude_left is not None:
            mask &= ~exclude_left
        if exclude_right is not None:
            v, u = np.nonzero(mask)
            ur = np.clip(np.rint(u - disp[v, u]).astype(int), 0, cam.width - 1)
            bad = exclude_right[v, ur]
            mask[v[bad], u[bad]] = False
        v, u = np.nonzero(mask)
        return cam.reproject(disp, mask), np.column_stack([v, u])


def project(points: np.ndarray, cam: StereoCamera) -> Tuple[np.ndarray, np.ndarray]:
    """Pixels (N, 2) u, v of optical-frame points, and the mask of those in front (z > 0.05)."""
    z = points[:, 2]
    front = z > 0.05
    zz = np.where(front, z, 1.0)
    return np.column_stack([cam.fx * points[:, 0] / zz + cam.cx,
                            cam.fy * points[:, 1] / zz + cam.cy]), front


def hull_mask(shape: Tuple[int, int], polygons: Sequence[np.ndarray],
              dilate: int = 0) -> np.ndarray:
    """A bool image mask of the filled convex hulls of pixel point sets (each (N, 2) u, v)."""
    mask = np.zeros(shape, dtype=np.uint8)
    for pts in polygons:
        if len(pts) < 3:
            continue
        big = 4.0 * max(shape)
        p = np.clip(pts, -big, big).astype(np.int32)
        cv2.fillConvexPoly(mask, cv2.convexHull(p), 1)
    if dilate > 0:
        k = 2 * dilate + 1
        mask = cv2.dilate(mask, np.ones((k, k), np.uint8))
    return mask.astype(bool)


def cloud_fields(points: np.ndarray, rgb: Optional[np.ndarray] = None) -> bytes:
    """PointCloud2 data for float32 x, y, z (and rgb packed in a float32) points, row-major."""
    n = len(points)
    if rgb is None:
        return np.asarray(points, dtype=np.float32).tobytes()
    rec = np.zeros(n, dtype=[('x', '<f4'), ('y', '<f4'), ('z', '<f4'), ('rgb', '<u4')])
    rec['x'], rec['y'], rec['z'] = points[:, 0], points[:, 1], points[:, 2]
    c = np.asarray(rgb, dtype=np.uint32)
    rec['rgb'] = (c[:, 0] << 16) | (c[:, 1] << 8) | c[:, 2]
    return rec.tobytes()


def machine_masks(machine: MachineModel, cam: StereoCamera,
                  poses: Sequence[Tuple[np.ndarray, np.ndarray]],
                  bodies: Sequence[str] = ('boom', 'stick', 'bucket'), margin: float = 0.1,
                  dilate: int = 2) -> List[np.ndarray]:
    """Image masks of the machine's own bodies (at its current joints) for cameras at `poses`
    (optical frame position and rotation in base_link): the hulls of their projected outlines,
    grown by `margin` [m] and `dilate` [px]."""
    outlines = machine.outlines(bodies, margin)
    masks = []
    for pos, rot in poses:
        polys = []
        for outline in outlines:
            uv, front = project((outline - pos) @ rot, cam)
            polys.append(uv[front])
        masks.append(hull_mask((cam.height, cam.width), polys, dilate))
    return masks


def stereo_cloud(matcher: StereoMatcher, cam: StereoCamera, left: np.ndarray,
                 right: np.ndarray, colour: Optional[np.ndarray],
                 left_pose: Tuple[np.ndarray, np.ndarray],
                 right_pose: Tuple[np.ndarray, np.ndarray], machine: Optional[MachineModel],
                 mask_margin: float = 0.1, voxel: float = 0.05, view_window: int = 2,
                 bodies: Sequence[str] = ('boom', 'stick', 'bucket')
                 ) -> Tuple[np.ndarray, np.ndarray, DepthView]:
    """The pair's cloud in base_link: SGBM on the grey images, the machine masked out of both
    (if a MachineModel at the images' joints is given), reprojection, then a voxel filter
    (open3d, averaging) of `voxel` [m]. Returns (points (N, 3) [m], colours (N, 3) 0..255,
    the left camera's depth image as free-space evidence for the fit). `bodies`: the machine's
    bodies masked in the images (a camera on the boom leaves the boom out: its outline seen
    from on it covers the image; the caller filters those points in 3D)."""
    masks = (None, None)
    if machine is not None and bodies:
        masks = machine_masks(machine, cam, (left_pose, right_pose), bodies=bodies,
                              margin=mask_margin)
    pts, pix = matcher.points(left, right, cam, masks[0], masks[1])
    pos, rot = left_pose
    # The depth image for the free-space check holds, at each pixel, the nearest depth seen
    # within `view_window` px: a model point is seen through only where nothing around its
    # pixel is as near, not at a silhouette's edge or on a wall top one pixel wide.
    depth = np.full((cam.height, cam.width), np.inf, dtype=np.float32)
    depth[pix[:, 0], pix[:, 1]] = pts[:, 2]
    k = 2 * view_window + 1
    depth = cv2.erode(depth, np.ones((k, k), np.uint8))
    depth[np.isinf(depth)] = np.nan
    view = DepthView(cam.fx, cam.fy, cam.cx, cam.cy, np.asarray(pos), np.asarray(rot), depth)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts @ rot.T + pos))
    if colour is not None:
        pcd.colors = o3d.utility.Vector3dVector(colour[pix[:, 0], pix[:, 1]] / 255.0)
    if voxel > 0.0 and len(pts):
        pcd = pcd.voxel_down_sample(voxel)
    points = np.asarray(pcd.points)
    colours = np.asarray(pcd.colors) * 255.0 if colour is not None else \
        np.zeros((len(points), 3))
    return points, colours, view


def footprint_in_view(x: float, y: float, yaw: float, footprint: np.ndarray, top: float,
                      cam: StereoCamera, pos: np.ndarray, rot: np.ndarray,
                      margin: float = 0.2) -> bool:
    """Could a camera (optical frame pos, rot in base_link) see any of a truck at x, y, yaw?

    The truck's box (footprint ranges [[x0, x1], [y0, y1]] [m] of the truck frame, from the
    ground to `top` [m]) is projected; `margin` [rad] widens the field of view.
    """
    c, s = math.cos(yaw), math.sin(yaw)
    corners = np.array([[x + c * u - s * v, y + s * u + c * v, z]
                        for u in footprint[0] for v in footprint[1] for z in (0.0, top)])
    local = (corners - pos) @ rot
    z = local[:, 2]
    if np.all(z <= 0.05):
        return False
    half_w = math.atan2(cam.width / 2.0, cam.fx) + margin
    half_h = math.atan2(cam.height / 2.0, cam.fy) + margin
    ax = np.arctan2(local[:, 0], np.maximum(z, 1e-6))
    ay = np.arctan2(local[:, 1], np.maximum(z, 1e-6))
    front = z > 0.05
    # The box is in view if its corners in front do not all lie beyond one side of the view.
    return not (np.all(ax[front] > half_w) or np.all(ax[front] < -half_w)
                or np.all(ay[front] > half_h) or np.all(ay[front] < -half_h))
