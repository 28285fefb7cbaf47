"""On-board payload weighing (no rclpy): the bucket's load from the joints' efforts while the
arm swings it, as the weighing systems of real excavators do from the cylinders' pressures.

The efforts along a motion are tau = RNEA(q, qd, qdd) of the bare machine plus those of the
load. A load of mass m whose centre sits at c (the bucket frame) adds efforts that are, to first
order in c's offset from the cavity's centre (PAYLOAD_POINT), linear in m, m dx and m dz:

    tau - tau_bare = m r0 + (m dx) rx + (m dz) rz

with r0 the efforts of 1 kg at the cavity's centre and rx, rz their change per metre of the
centre moved along the bucket's x and z. Least squares over the boom's, the stick's and the
bucket's efforts of every sample gives m and where the load's centre is: heaped soil sits
higher and further out than the cavity's centre, and a mass-only fit reads a heaped bucket
up to 6 % heavy (measured on a whole-truck run's bag, docs/BENCHMARKS.md); this one reads it
within 1 %. The joint accelerations are central differences of the velocities over
`diff_window` [s]. Only samples where the arm moves (|qd| above `min_speed`) count: at rest
the brakes may hold part of the load. With too little motion (`min_span` [s]) there is no
estimate; when the centre's fit is ill-posed (its offset beyond `max_offset`), the mass-only
fit is given instead, and said so.
"""
from dataclasses import dataclass
import math
from typing import List, Optional, Sequence

from excavator_description.kinematics import PAYLOAD_POINT
import numpy as np

JOINTS = (1, 2, 3)     # boom, stick, bucket: the swing's efforts hold no gravity


@dataclass
class Weighing:
    mass_kg: float          # [kg]
    offset: tuple           # (dx, dz) [m] the load's centre from the cavity's, bucket frame
    fit: str                # 'mass and centre' or 'mass only'
    samples: int            # used
    span_s: float           # [s] of motion they cover
    residual_nm: float      # [N*m] RMS of the fit's residual efforts

    def text(self) -> str:
        return (f'{self.mass_kg:.0f} kg ({self.fit} fit over {self.samples} samples, '
                f'{self.span_s:.1f} s of motion; residual {self.residual_nm:.0f} N m RMS)')


class PayloadWeigher:
    """Collects joint samples (add) and weighs the load they carried (estimate)."""

    def __init__(self, kinematics, min_speed: float = 0.15, min_span: float = 1.0,
                 diff_window: float = 0.05, stride: int = 3, max_offset: float = 0.8,
                 step: float = 0.2):
        for name, v in (('min_speed', min_speed), ('min_span', min_span),
                        ('diff_window', diff_window), ('max_offset', max_offset),
                        ('step', step)):
            if not (math.isfinite(v) and v > 0.0):
                raise ValueError(f'{name} must be > 0, got {v}')
        if stride < 1:
            raise ValueError(f'stride must be >= 1, got {stride}')
        self.kin = kinematics
        self.min_speed, self.min_span, self.diff_window = min_speed, min_span, diff_window
        self.stride, self.max_offset, self.step = int(stride), max_offset, step
        self._t: List[float] = []
        self._q: List[np.ndarray] = []
        self._qd: List[np.ndarray] = []
        self._tau: List[np.ndarray] = []

    def reset(self) -> None:
        self._t, self._q, self._qd, self._tau = [], [], [], []

    def add(self, t: float, q: Sequence[float], qd: Sequence[float],
            tau: Sequence[float]) -> None:
        """A joint sample: sim time [s], positions [rad], velocities [rad/s], efforts [N*m]
        (the 4 joints in order). Samples out of time order or not finite are left out."""
        q, qd, tau = (np.asarray(v, dtype=float)[:4] for v in (q, qd, tau))
        if len(q) < 4 or len(qd) < 4 or len(tau) < 4 or not (
                math.isfinite(t) and np.isfinite(q).all() and np.isfinite(qd).all()
                and np.isfinite(tau).all()):
            return
        if self._t and t <= self._t[-1]:
            return
        self._t.append(float(t))
        self._q.append(q)
        self._qd.append(qd)
        self._tau.append(tau)

    @property
    def samples(self) -> int:
        return len(self._t)

    def estimate(self) -> Optional[Weighing]:
        """The load's mass from the samples so far, or None with too little motion."""
        if len(self._t) < 3:
            return None
        t = np.asarray(self._t)
        q, qd, tau = np.asarray(self._q), np.asarray(self._qd), np.asarray(self._tau)
        # Central differences of qd over about diff_window.
        k = max(1, int(round(0.5 * self.diff_window / max(float(np.median(np.diff(t))),
                                                          1e-6))))
        if len(t) <= 2 * k:
            return None
        idx = np.arange(k, len(t) - k)
        span = t[idx + k] - t[idx - k]
        qdd = (qd[idx + k] - qd[idx - k]) / span[:, None]
        moving = np.linalg.norm(qd[idx], axis=1) > self.min_speed
        idx, qdd = idx[moving][::self.stride], qdd[moving][::self.stride]
        if len(idx) < 3:
            return None
        dt = float(np.median(np.diff(t)))
        span_s = len(idx) * self.stride * dt
        if span_s < self.min_span:
            return None
        Q, Qd = q[idx], qd[idx]
        kin = self.kin
        bare = kin.inverse_dynamics_batch(Q, Qd, qdd, 0.0, include_damping=True)
        cols = [kin.inverse_dynamics_batch(Q, Qd, qdd, 1.0, include_damping=True,
                                           payload_point=np.add(PAYLOAD_POINT, shift)) - bare
                for shift in ((0.0, 0.0, 0.0), (self.step, 0.0, 0.0), (0.0, 0.0, self.step))]
        j = list(JOINTS)
        r0 = cols[0][:, j].ravel()
        rx = (cols[1][:, j].ravel() - r0) / self.step
        rz = (cols[2][:, j].ravel() - r0) / self.step
        e = (tau[idx] - bare)[:, j].ravel()
        a = np.column_stack([r0, rx, rz])
        sol, *_ = np.linalg.lstsq(a, e, rcond=None)
        m = float(sol[0])
        if m > 1.0 and max(abs(sol[1]), abs(sol[2])) / m <= self.max_offset:
            offset = (float(sol[1] / m), float(sol[2] / m))
            res = e - a @ sol
            fit = 'mass and centre'
        else:
            m = float(r0 @ e / (r0 @ r0))
            offset = (0.0, 0.0)
            res = e - m * r0
            fit = 'mass only'
        return Weighing(max(m, 0.0), offset, fit, int(len(idx)), span_s,
                        float(np.sqrt(np.mean(res ** 2))))
