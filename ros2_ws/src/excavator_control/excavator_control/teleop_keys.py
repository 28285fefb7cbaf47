"""The keyboard teleop's logic: key map, held keys, speed scale, status line (no rclpy).

A terminal gives no key-release events, only the key and, while it is held, the terminal's
auto-repeat. So a key drives its axis for `hold` seconds (wall time) after its last press or
repeat: holding a key moves the arm steadily, letting go stops it `hold` later. The hold must
be longer than the terminal's auto-repeat delay (commonly 0.25 to 0.6 s), or the motion
stutters once at the start. The opposite key of an axis replaces the first at once; space
stops everything at once.

Keys (the same four pairs in both modes; the mode says what they move):

    a / d   joint: swing left / right        task: y + / - (left / right)
    w / s   joint: boom up / down            task: z + / - (up / down)
    i / k   joint: stick out / in            task: x + / - (forward / back)
    j / l   joint: bucket curl / open        task: q + / - (curl / open)
    m       switch joint / task mode (stops)  space   stop all axes
    + / -   speed scale up / down by 10 %     1 .. 9, 0   speed scale 10 .. 90 %, 100 %
    e       EMERGENCY STOP (control/emergency_stop)   r   release the emergency stop
    h or ?  this help                         q or Ctrl-C   quit (sends zero rates first)

Full-scale rates (scale 100 %): joint swing 1.0, boom 0.6, stick 0.8, bucket 1.2 rad/s; task
x, y 1.5 m/s, z 1.0 m/s, q 1.0 rad/s. The control node clamps whatever it gets to the
machine's limits (teleop_speed_fraction, teleop_task_speed_limit, teleop_pitch_rate_limit).
"""
from dataclasses import dataclass
from typing import Dict, List, Optional, Sequence, Tuple

import numpy as np

# key: (axis slot, direction)
KEYS: Dict[str, Tuple[int, int]] = {
    'a': (0, 1), 'd': (0, -1), 'w': (1, 1), 's': (1, -1),
    'i': (2, 1), 'k': (2, -1), 'j': (3, 1), 'l': (3, -1)}


@dataclass(frozen=True)
class Axis:
    index: int          # into TeleopCommand.velocity
    sign: int           # the velocity's sign for the slot's + key
    full: float         # [rad/s] or [m/s] at scale 1
    unit: str
    plus: str           # what the + key does
    minus: str


AXES: Dict[str, List[Axis]] = {
    # Joint signs: boom and stick rotate about +y, where a positive angle lowers the boom and
    # folds the stick in; the bucket's positive angle curls it.
    'joint': [Axis(0, 1, 1.0, 'rad/s', 'swing left', 'swing right'),
              Axis(1, -1, 0.6, 'rad/s', 'boom up', 'boom down'),
              Axis(2, -1, 0.8, 'rad/s', 'stick out', 'stick in'),
              Axis(3, 1, 1.2, 'rad/s', 'bucket curl', 'bucket open')],
    'task': [Axis(1, 1, 1.5, 'm/s', 'y+ left', 'y- right'),
             Axis(2, 1, 1.0, 'm/s', 'z+ up', 'z- down'),
             Axis(0, 1, 1.5, 'm/s', 'x+ forward', 'x- back'),
             Axis(3, 1, 1.0, 'rad/s', 'q+ curl', 'q- open')],
}
HELP = __doc__[__doc__.index('Keys'):__doc__.index('Full-scale')].rstrip()
SCALE_STEP = 0.1
SCALE_MIN = 0.1


class KeyboardTeleop:
    """Held keys, mode and speed scale; velocity(now) is what to send (now: wall time [s])."""

    def __init__(self, mode: str = 'joint', scale: float = 0.3, hold: float = 0.6):
        if mode not in AXES:
            raise ValueError(f"mode must be 'joint' or 'task', got {mode!r}")
        if not SCALE_MIN <= scale <= 1.0:
            raise ValueError(f'scale must be within [{SCALE_MIN}, 1], got {scale}')
        if not 0.05 <= hold <= 5.0:
            raise ValueError(f'hold must be within [0.05, 5] s, got {hold}')
        self.mode = mode
        self.scale = scale
        self.hold = hold
        self.held: Dict[int, Tuple[int, float]] = {}  # slot: (direction, until [s])

    def handle(self, key: str, now: float) -> Optional[str]:
        """Take one key at wall time now [s]. Returns 'quit', 'estop', 'release', 'help' or
        None (the state changed, or the key means nothing)."""
        if key in KEYS:
            slot, direction = KEYS[key]
            self.held[slot] = (direction, now + self.hold)
        elif key == ' ':
            self.held.clear()
        elif key == 'm':
            self.mode = 'task' if self.mode == 'joint' else 'joint'
            self.held.clear()
        elif key in ('+', '='):
            self.scale = min(round(self.scale + SCALE_STEP, 2), 1.0)
        elif key in ('-', '_'):
            self.scale = max(round(self.scale - SCALE_STEP, 2), SCALE_MIN)
        elif key.isdigit():
            self.scale = 1.0 if key == '0' else int(key) / 10.0
        elif key == 'e':
            self.held.clear()
            return 'estop'
        elif key == 'r':
            return 'release'
        elif key in ('h', '?'):
            return 'help'
        elif key in ('q', '\x03', '\x04'):
            self.held.clear()
            return 'quit'
        return None

    def _active(self, now: float) -> Dict[int, int]:
        for slot in [s for s, (_, until) in self.held.items() if until <= now]:
            del self.held[slot]
        return {slot: direction for slot, (direction, _) in self.held.items()}

    def velocity(self, now: float) -> np.ndarray:
        """TeleopCommand.velocity for the keys held at wall time now [s]."""
        v = np.zeros(4)
        for slot, direction in self._active(now).items():
            axis = AXES[self.mode][slot]
            v[axis.index] = direction * axis.sign * axis.full * self.scale
        return v

    def moving(self, now: float) -> bool:
        return bool(self._active(now))

    def describe(self, now: float) -> str:
        """What the held keys do, e.g. 'boom up 0.18 rad/s, swing left 0.30 rad/s'."""
        parts = []
        for slot, direction in sorted(self._active(now).items()):
            axis = AXES[self.mode][slot]
            parts.append(f'{axis.plus if direction > 0 else axis.minus} '
                         f'{axis.full * self.scale:.2f} {axis.unit}')
        return ', '.join(parts) or 'at rest'


def status_line(teleop: KeyboardTeleop, now: float, joints: Optional[Sequence[float]],
                task: Optional[Sequence[float]], control: str, note: str = '',
                width: int = 160) -> str:
    """One line: mode, scale, command, joints [rad], pivot [m] and q [rad], control's state."""
    parts = [f'{teleop.mode:5s} {teleop.scale * 100:3.0f} %', teleop.describe(now)]
    if joints is not None:
        parts.append('joints ' + ' '.join(f'{v:+.3f}' for v in joints) + ' rad')
    else:
        parts.append('no joint states')
    if task is not None:
        parts.append(f'pivot {task[0]:+.2f} {task[1]:+.2f} {task[2]:+.2f} m q {task[3]:.2f} rad')
    parts.append(f'control: {control or "not heard"}')
    if note:
        parts.append(note)
    line = ' | '.join(parts)
    return line if len(line) <= width else line[:max(width - 1, 0)] + '>'
