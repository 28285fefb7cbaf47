"""Frozen camera images (no rclpy): pixels that do not change while the camera moves.

A camera driver that hangs, or a bridge that republishes its last frame, sends the same pixels
with new stamps. Nothing in the stamps or the rate shows it. What does: the cameras ride on the
machine's upper structure, and a camera that swings, lifts or turns sees another part of the
world, so its pixels must change. Two pairs with the same bytes (a digest of both images) while
the camera's optical frame moved more than `min_travel` or turned more than `min_turn` since the
first of them are frozen. At rest nothing can be told: a still scene and a still camera give the
same image (the simulator's renders have no sensor noise), and such pairs are not judged.
Once frozen, pairs stay frozen until the pixels change.
"""
from dataclasses import dataclass
import hashlib
import math
from typing import Optional

import numpy as np


@dataclass
class FreezeConfig:
    min_travel: float = 0.05     # m the camera moves with the same pixels: frozen
    min_turn: float = math.radians(1.0)   # rad it turns with the same pixels: frozen


def digest(*images) -> bytes:
    """A digest of the images' bytes (anything with the buffer protocol)."""
    h = hashlib.blake2b(digest_size=16)
    for im in images:
        h.update(memoryview(im).cast('B'))
    return h.digest()


def turn_angle(r0: np.ndarray, r1: np.ndarray) -> float:
    """The angle [rad] of the rotation between two rotation matrices."""
    c = (float(np.trace(r0.T @ r1)) - 1.0) / 2.0
    return math.acos(max(-1.0, min(1.0, c)))


class FreezeDetector:
    """Feed every pair that is processed, with the camera's pose at its stamp."""

    def __init__(self, config: Optional[FreezeConfig] = None):
        self.cfg = config or FreezeConfig()
        self.reset()

    def reset(self) -> None:
        self._digest: Optional[bytes] = None
        self._pos = np.zeros(3)
        self._rot = np.eye(3)
        self._t0 = 0.0
        self.repeats = 0          # pairs with the same pixels after the first
        self.frozen = False

    def update(self, t: float, pair_digest: bytes, position: np.ndarray,
               rotation: np.ndarray) -> Optional[str]:
        """None for a pair that may be fresh; for a frozen one, why (for a person)."""
        if pair_digest != self._digest or t < self._t0:
            # New pixels (or a new time base): fresh, and the start of any later repeat.
            self._digest, self._t0 = pair_digest, t
            self._pos, self._rot = np.asarray(position, float), np.asarray(rotation, float)
            self.repeats, self.frozen = 0, False
            return None
        self.repeats += 1
        travel = float(np.linalg.norm(np.asarray(position, float) - self._pos))
        turn = turn_angle(self._rot, np.asarray(rotation, float))
        if not self.frozen and (travel > self.cfg.min_travel or turn > self.cfg.min_turn):
            self.frozen = True
        if not self.frozen:
            return None
        return (f'images frozen: the same pixels in {self.repeats + 1} pairs over '
                f'{t - self._t0:.1f} s of sim time while the camera moved {travel:.2f} m and '
                f'turned {math.degrees(turn):.1f} deg; is the camera driver stuck? The pairs '
                'are ignored until the pixels change')
