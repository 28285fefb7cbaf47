"""The MuJoCo bridge's stereo process: the `mujoco_stereo` node.

It renders the left and right cameras of the same scene offscreen (MUJOCO_GL=egl) from the state
that the physics process publishes on mujoco_sim/state (the machine, the payload, the truck and
the obstacles), and stamps each pair with the sim time of the state it shows. Rendering is the
heaviest part of the simulator, so it has a process of its own; when it cannot keep up it
renders the newest state and drops older ones.
"""
import threading
import time
from typing import Optional

from excavator_common import images
from excavator_common.diagnostics import Diagnostics
from excavator_common.params import choice_check, declare, Param
from excavator_common.qos import SENSOR
from excavator_common.spin import spin
from excavator_common.timeutil import to_stamp
import numpy as np
import rclpy
from rclpy.node import Node
from sensor_msgs.msg import CameraInfo, CompressedImage, Image
from std_msgs.msg import Float64, Float64MultiArray

from . import faults
from .scene import Scene, scene_for_state, state_layout
from .sensors import StereoRig
from .sim_node import ACK_TOPIC, STATE_QOS, STATE_TOPIC


class StereoNode(Node):
    """Publishes stereo/{left,right}/image_raw and camera_info, rectified pinhole images, and
    stereo/{left,right}/image_raw/compressed (PNG or JPEG) while that has a subscriber."""

    def __init__(self):
        super().__init__('mujoco_stereo')
        p = declare(self, [
            Param('width', 640, 'image width', 'px', 64, 1920, read_only=True),
            Param('height', 480, 'image height', 'px', 48, 1080, read_only=True),
            Param('rate', 10.0, 'highest stereo rate in sim time', 'Hz', 0.1, 60.0),
            Param('left_frame_id', 'stereo_left_optical', 'optical frame of the left camera'),
            Param('right_frame_id', 'stereo_right_optical', 'optical frame of the right camera'),
            Param('fault_stereo', 'none', 'injected fault: none, or freeze (the pixels of the '
                  'last pair published again with new stamps)',
                  check=faults.check(faults.STEREO_FAULTS)),
            Param('compressed_format', 'png', 'image_raw/compressed: png (lossless) or jpeg',
                  check=choice_check(images.FORMATS)),
            Param('jpeg_quality', 90, 'JPEG quality of image_raw/compressed', '', 1, 100),
            Param('png_level', 1, 'PNG compression level of image_raw/compressed (0: none, '
                  '9: smallest and slowest)', '', 0, 9),
            Param('boom_rate', 0.0, 'rate of the boom pair (cameras boom_stereo_left/right, '
                  'looking down from the boom at the pile and the bed) in sim time; 0: off',
                  'Hz', 0.0, 30.0, read_only=True),
        ])
        self.freeze = faults.StereoFreeze()
        self.freeze.set(p['fault_stereo'])
        self.add_post_set_parameters_callback(self._on_params_applied)
        self.p = p
        self.scene: Optional[Scene] = None
        self.rig: Optional[StereoRig] = None
        self.boom_rig: Optional[StereoRig] = None
        self._boom_last = -1.0  # sim time of the last boom pair
        self._soil_version = -1  # the soil heights last sent to the GPU (SoilSim.version)
        self._latest = None
        self._last_stamp = -1.0
        self._cv = threading.Condition()
        self._stop = False
        self.frames = 0
        # /diagnostics: image pairs per second of sim time against `rate`, the wall time of
        # a render, and the renders that failed.
        self.diag = Diagnostics(self)
        self.pair_rate = self.diag.rate('image pair rate', p['rate'])
        self.render_time = self.diag.latency('render time', warn_s=0.5, error_s=5.0)
        self.failures = self.diag.drops('renders failed', warn=1, error=1, word='failed')
        self.encode_time = self.diag.latency('compression time', warn_s=0.1, error_s=1.0)
        qos = SENSOR
        self.pubs = {side: (self.create_publisher(Image, f'stereo/{side}/image_raw', qos),
                            self.create_publisher(CameraInfo, f'stereo/{side}/camera_info', qos))
                     for side in ('left', 'right')}
        # image_transport's compressed plugin's names: encoded only while someone listens.
        self.compressed_pubs = {side: self.create_publisher(
            CompressedImage, f'stereo/{side}/image_raw/compressed', qos)
            for side in ('left', 'right')}
        self.boom_pubs = {}
        if p['boom_rate'] > 0.0:
            self.boom_pubs = {side: (
                self.create_publisher(Image, f'boom_stereo/{side}/image_raw', qos),
                self.create_publisher(CameraInfo, f'boom_stereo/{side}/camera_info', qos))
                for side in ('left', 'right')}
            self.boom_rate = self.diag.rate('boom pair rate', p['boom_rate'])
        self.create_subscription(Float64MultiArray, STATE_TOPIC, self._on_state, STATE_QOS)
        # Tells the physics which state was rendered (or skipped, or failed), for its
        # stereo_sync: the physics waits for this as long as this node is in the graph.
        self.ack_pub = self.create_publisher(Float64, ACK_TOPIC, 10)
        self._thread = threading.Thread(target=self._render_loop, name='render', daemon=True)
        self._thread.start()
        self.get_logger().info(f'stereo {p["width"]}x{p["height"]} at up to {p["rate"]} Hz '
                               'of sim time, waiting for mujoco_sim/state')

    def _on_params_applied(self, changes) -> None:
        for change in changes:
            if change.name in ('compressed_format', 'jpeg_quality', 'png_level'):
                self.p[change.name] = change.value    # settable while running
            if change.name == 'fault_stereo':
                self.freeze.set(str(change.value))
                self.get_logger().warning(f'stereo: injected fault {change.value}')

    def _on_state(self, msg: Float64MultiArray) -> None:
        with self._cv:
            self._latest = np.asarray(msg.data, dtype=float)
            self._cv.notify()

    def _ensure_scene(self, state: np.ndarray) -> None:
        """Build the scene once, with as many particles and obstacle slots as the physics
        process has (the state vector says: scene.state_layout)."""
        if self.scene is not None:
            return
        n_particles, slots = state_layout(state)
        self.scene = scene_for_state(state)
        self.rig = StereoRig(self.scene.model, self.p['width'], self.p['height'])
        if self.boom_pubs:
            self.boom_rig = StereoRig(self.scene.model, self.p['width'], self.p['height'],
                                      'boom_stereo_left', 'boom_stereo_right',
                                      renderer=self.rig.renderer)
        soil = self.scene.soil
        self.get_logger().info(f'scene built with {n_particles} particles and {slots} obstacle '
                               f'slots' + (f', the pile at ({soil.cfg.pile_xy[0]:.2f}, '
                                           f'{soil.cfg.pile_xy[1]:.2f}) m' if soil else '')
                               + f'; baseline {self.rig.baseline:.3f} m, fx '
                               f'{self.rig.camera.fx:.1f} px')

    def _render_loop(self) -> None:
        period = 1.0 / self.p['rate']
        while True:
            with self._cv:
                while self._latest is None and not self._stop:
                    self._cv.wait(0.5)
                if self._stop:
                    break
                state, self._latest = self._latest, None
            try:
                self._ensure_scene(state)
                t = state[0]
                if t < self._last_stamp:
                    self._last_stamp = -1.0  # the sim was reset
                if self._last_stamp >= 0.0 and t - self._last_stamp < period - 1e-6:
                    self.ack_pub.publish(Float64(data=float(t)))
                    continue
                began = time.monotonic()
                self.scene.apply_state_vector(state)
                soil = self.scene.soil
                changed = soil is not None and soil.version != self._soil_version
                if changed:
                    self._soil_version = soil.version
                left, right = self.rig.render(self.scene.data, upload_hfields=changed)
                self.render_time.add(time.monotonic() - began)
                self._publish(t, *self.freeze.pair(left, right))
                if self.boom_rig is not None and (
                        self._boom_last < 0.0 or t < self._boom_last
                        or t - self._boom_last >= 1.0 / self.p['boom_rate'] - 1e-6):
                    self._publish_pair(t, self.boom_rig, self.boom_rig.render(self.scene.data),
                                       self.boom_pubs, 'boom_stereo')
                    self.boom_rate.tick(t)
                    self._boom_last = t
                self.pair_rate.tick(t)
                self.ack_pub.publish(Float64(data=float(t)))
                self._last_stamp = t
                self.frames += 1
            except Exception as exc:  # noqa: BLE001 - keep rendering; say what went wrong
                if not rclpy.ok():
                    break  # shutting down: the publishers are gone
                self.failures.add(str(exc))
                self.get_logger().error(f'stereo render failed: {exc}',
                                        throttle_duration_sec=5.0)
                try:  # done with this state, if without images: the physics must not wait
                    self.ack_pub.publish(Float64(data=float(state[0])))
                except Exception:  # noqa: BLE001 - a state without a time: nothing to ack
                    pass
        if self.boom_rig:
            self.boom_rig.close()  # shares the rig's renderer: closes nothing of its own
        if self.rig:  # the GL context belongs to this thread: free it here
            self.rig.close()

    def camera_info(self, side: str, stamp, rig: Optional[StereoRig] = None) -> CameraInfo:
        rig = rig or self.rig
        cam = rig.camera
        info = CameraInfo()
        info.header.stamp = stamp
        info.header.frame_id = self.p[f'{side}_frame_id']
        info.width, info.height = cam.width, cam.height
        info.distortion_model = 'plumb_bob'
        info.d = [0.0] * 5
        info.k = cam.k().reshape(-1).tolist()
        info.r = np.eye(3).reshape(-1).tolist()
        tx = -cam.fx * rig.baseline if side == 'right' else 0.0
        info.p = [cam.fx, 0.0, cam.cx, tx, 0.0, cam.fy, cam.cy, 0.0, 0.0, 0.0, 1.0, 0.0]
        return info

    def _publish_pair(self, t: float, rig: StereoRig, pair, pubs, prefix: str) -> None:
        """A pair of another rig (the boom's): images and camera_info, no compressed."""
        stamp = to_stamp(t)
        for side, pixels in zip(('left', 'right'), pair):
            frame = f'{prefix}_{side}_optical'
            img = Image()
            img.header.stamp = stamp
            img.header.frame_id = frame
            img.height, img.width = pixels.shape[:2]
            img.encoding = 'rgb8'
            img.step = img.width * 3
            img.data = pixels.tobytes()
            info = self.camera_info(side, stamp, rig)
            info.header.frame_id = frame
            pubs[side][0].publish(img)
            pubs[side][1].publish(info)

    def _publish(self, t: float, left: np.ndarray, right: np.ndarray) -> None:
        stamp = to_stamp(t)
        for side, pixels in (('left', left), ('right', right)):
            img = Image()
            img.header.stamp = stamp
            img.header.frame_id = self.p[f'{side}_frame_id']
            img.height, img.width = pixels.shape[:2]
            img.encoding = 'rgb8'
            img.is_bigendian = 0
            img.step = img.width * 3
            img.data = pixels.tobytes()
            image_pub, info_pub = self.pubs[side]
            image_pub.publish(img)
            info_pub.publish(self.camera_info(side, stamp))
            compressed = self.compressed_pubs[side]
            if compressed.get_subscription_count() > 0:
                began = time.monotonic()
                msg = CompressedImage(header=img.header)
                msg.format, data = images.encode(pixels, self.p['compressed_format'],
                                                 self.p['jpeg_quality'], self.p['png_level'])
                msg.data = data
                compressed.publish(msg)
                self.encode_time.add(time.monotonic() - began)

    def stop(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout=5.0)


def main(args=None) -> None:
    spin(lambda: [StereoNode()], args=args, name='mujoco_stereo')


if __name__ == '__main__':
    main()
