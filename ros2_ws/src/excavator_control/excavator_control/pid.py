"""Joint PID with anti-windup and a model feed-forward, limited to the effort limits (no rclpy).

The law, per joint j, at each control step (the paper's Fig. 4: PID plus feed-forward):

    e  = q_ref - q                     [rad]      position error
    ed = qd_ref - qd                   [rad/s]    velocity error, from the measured velocity
    ff = RNEA(q_ref, qd_ref, qdd_ref; payload) + damping * qd_ref                 [N*m]
    tau = clip(ff + kp e + I + kd ed, -effort_limit, effort_limit)                 [N*m]
    I  += ki e dt    (only while that does not push a saturated output further; |I| <= i_limit)

* The feed-forward is pinocchio's RNEA on the one MJCF model (excavator_description's
  kinematics core): gravity with the payload as a point mass in the bucket, M(q) qdd_ref (the
  joint armature included, as MuJoCo has it), the Coriolis/centrifugal terms and the MJCF joint
  damping at the reference velocity. It is evaluated on the reference, not the measurement, so it
  is a true feed-forward: noise-free and independent of the feedback.
* The derivative acts on the velocity error with the measured joint velocity (no derivative kick
  when the reference steps, and no numerical differentiation).
* I is kept as a torque [N*m], not as the integral of e, so that a change of ki while running
  does not make the output jump (bumpless).
* Anti-windup by clamping (conditional integration): while the output saturates at an effort
  limit, the integrator only takes steps that pull the output back from that limit; and |I| is
  bounded by i_limit [N*m] in any case.
* The output is clipped to the model's effort limits (ExcavatorKinematics.effort_limit), the
  same limits the simulator clips to, so what is sent is what is applied; the anti-windup needs
  to know about the clipping, so it happens here.
"""
from __future__ import annotations

from dataclasses import dataclass, field
import math
from typing import Optional, Sequence

import numpy as np

N_JOINTS = 4


def _as4(value: Sequence[float], name: str) -> np.ndarray:
    arr = np.asarray(value, dtype=float)
    if arr.shape != (N_JOINTS,):
        raise ValueError(f'{name} must have {N_JOINTS} values (one per joint), got shape '
                         f'{arr.shape}')
    return arr


@dataclass
class PidGains:
    """Gains of the four joint PIDs, in joint order (swing, boom, stick, bucket).

    kp [N*m/rad], ki [N*m/(rad*s)], kd [N*m*s/rad], i_limit [N*m]: the largest torque the
    integrator may hold.
    """

    kp: np.ndarray
    ki: np.ndarray
    kd: np.ndarray
    i_limit: np.ndarray

    @classmethod
    def from_lists(cls, kp: Sequence[float], ki: Sequence[float], kd: Sequence[float],
                   i_limit: Sequence[float]) -> 'PidGains':
        """Build gains from four sequences; raises ValueError with gains_problem's reason."""
        why = gains_problem(kp=kp, ki=ki, kd=kd, i_limit=i_limit)
        if why:
            raise ValueError(why)
        return cls(_as4(kp, 'kp'), _as4(ki, 'ki'), _as4(kd, 'kd'), _as4(i_limit, 'i_limit'))


UNITS = {'kp': 'N*m/rad', 'ki': 'N*m/(rad*s)', 'kd': 'N*m*s/rad', 'i_limit': 'N*m'}


def gain_problem(name: str, value: Sequence[float]) -> Optional[str]:
    """Return why one gain vector is unacceptable (None if it is fine).

    A gain must have 4 finite values >= 0 (a negative gain makes the loop unstable; NaN would
    reach the actuators).
    """
    unit = UNITS.get(name, '')
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        return f'{name} must be 4 numbers [{unit}], got {value!r}'
    if arr.shape != (N_JOINTS,):
        return (f'{name} must have {N_JOINTS} values, one per joint (swing, boom, stick, '
                f'bucket), got {arr.size}')
    for j, v in enumerate(arr):
        if not math.isfinite(v):
            return f'{name}[{j}] must be finite, got {v} [{unit}]'
        if v < 0.0:
            return (f'{name}[{j}] = {v:g} [{unit}] is negative; a negative gain makes the loop '
                    'unstable: use a value >= 0')
    return None


def gains_problem(**gains: Sequence[float]) -> Optional[str]:
    """gain_problem for several named gain vectors: the first reason, or None."""
    for name, value in gains.items():
        why = gain_problem(name, value)
        if why:
            return why
    return None


@dataclass
class PidTerms:
    """One step's output [N*m] and its parts (for logs, tests and tuning)."""

    tau: np.ndarray          # what to send: clipped to the effort limits
    feed_forward: np.ndarray
    proportional: np.ndarray
    integral: np.ndarray
    derivative: np.ndarray
    saturated: np.ndarray = field(default_factory=lambda: np.zeros(N_JOINTS, bool))


class JointPid:
    """Four independent joint PIDs with clamping anti-windup, plus a given feed-forward."""

    def __init__(self, gains: PidGains, effort_limit: Sequence[float]):
        self.effort_limit = _as4(effort_limit, 'effort_limit')
        if np.any(~(self.effort_limit > 0.0)):
            raise ValueError(f'effort limits must be > 0 [N*m], got {self.effort_limit}')
        self.gains = gains
        self.i_term = np.zeros(N_JOINTS)  # [N*m]

    def set_gains(self, gains: PidGains) -> None:
        """Take new gains while running; the integrator's torque is kept (bumpless)."""
        self.gains = gains
        self.i_term = np.clip(self.i_term, -gains.i_limit, gains.i_limit)

    def reset(self) -> None:
        """Empty the integrator (a new hold pose, after a stop)."""
        self.i_term[:] = 0.0

    def update(self, error: Sequence[float], error_rate: Sequence[float],
               feed_forward: Sequence[float], dt: float) -> PidTerms:
        """One control step.

        error: q_ref - q [rad]; error_rate: qd_ref - qd [rad/s]; feed_forward [N*m];
        dt [s]: time since the previous step (the integrator does not step when dt <= 0 or is
        not finite). Non-finite inputs raise ValueError: nothing non-finite may reach the
        actuators.
        """
        e = _as4(error, 'error')
        ed = _as4(error_rate, 'error_rate')
        ff = _as4(feed_forward, 'feed_forward')
        if not np.isfinite(e.sum() + ed.sum() + ff.sum()):
            raise ValueError(f'PID inputs must be finite: error {e}, error_rate {ed}, '
                             f'feed_forward {ff}')
        g = self.gains
        p = g.kp * e
        d = g.kd * ed
        lim = self.effort_limit
        base = ff + p + d
        if dt > 0.0 and dt < math.inf:
            step = np.minimum(np.maximum(self.i_term + g.ki * e * dt, -g.i_limit), g.i_limit)
            raw = base + step
            # Clamping: refuse an integrator step that pushes further into saturation.
            winding = ((raw > lim) & (step > self.i_term)) | ((raw < -lim) & (step < self.i_term))
            self.i_term = np.where(winding, self.i_term, step)
        raw = base + self.i_term
        tau = np.minimum(np.maximum(raw, -lim), lim)
        return PidTerms(tau, ff, p, self.i_term.copy(), d, np.abs(raw) > lim)


class FeedForward:
    """tau_ff = RNEA(q, qd, qdd) with a payload in the bucket, plus the joint damping [N*m].

    kinematics: an excavator_description ExcavatorKinematics (not shared between threads).
    payload_kg [kg]: the mass in the bucket (a point mass at the cavity centre).
    """

    def __init__(self, kinematics, payload_kg: float = 0.0):
        self.kin = kinematics
        self.payload_kg = 0.0
        self.set_payload(payload_kg)

    def set_payload(self, payload_kg: float) -> None:
        payload_kg = float(payload_kg)
        if not math.isfinite(payload_kg) or payload_kg < 0.0:
            raise ValueError(f'payload_kg must be finite and >= 0 [kg], got {payload_kg}')
        self.payload_kg = payload_kg

    def torque(self, q: Sequence[float], qd: Sequence[float], qdd: Sequence[float]) -> np.ndarray:
        """Unclipped feed-forward torques [N*m] at q [rad], qd [rad/s], qdd [rad/s^2]."""
        qd, qdd = np.asarray(qd, dtype=float), np.asarray(qdd, dtype=float)
        if not (qd.any() or qdd.any()):
            return self.kin.gravity_torques(q, payload_kg=self.payload_kg)  # at rest: cheaper
        return self.kin.inverse_dynamics(q, qd, qdd, payload_kg=self.payload_kg,
                                         include_damping=True)

    def gravity(self, q: Sequence[float]) -> np.ndarray:
        """Gravity torques [N*m] with the payload at q [rad] (what holding needs)."""
        return self.kin.gravity_torques(q, payload_kg=self.payload_kg)


class JointController:
    """The joint-space law: feed-forward + PID, clipped to the model's effort limits."""

    def __init__(self, kinematics, gains: PidGains, payload_kg: float = 0.0):
        self.kin = kinematics
        self.feed_forward = FeedForward(kinematics, payload_kg)
        self.pid = JointPid(gains, kinematics.effort_limit)

    def command(self, q_ref: Sequence[float], qd_ref: Sequence[float],
                qdd_ref: Sequence[float], q: Sequence[float], qd: Sequence[float],
                dt: float, extra: Optional[Sequence[float]] = None) -> PidTerms:
        """Efforts [N*m] for a joint reference (q, qd, qdd) and a measurement (q, qd); extra
        [N*m]: the plan's own feed-forward on top of the model's (a dig's soil resistance)."""
        q_ref = _as4(q_ref, 'q_ref')
        qd_ref = _as4(qd_ref, 'qd_ref')
        ff = self.feed_forward.torque(q_ref, qd_ref, _as4(qdd_ref, 'qdd_ref'))
        if extra is not None:
            ff = ff + _as4(extra, 'extra')
        return self.pid.update(q_ref - _as4(q, 'q'), qd_ref - _as4(qd, 'qd'), ff, dt)
