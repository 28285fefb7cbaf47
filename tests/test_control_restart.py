"""A control restarted while the arm swings, in the real scene (MuJoCo, no ROS): the pure cores
of excavator_sim (Scene: brakes, payload, flow limits) and excavator_control (Supervisor: PID and
feed-forward with control.yaml's gains) in a closed loop at the simulator's 100 Hz.

The loaded arm swings at 0.6 rad/s; control stops commanding (killed) at t_kill; a fresh
Supervisor (a new process) takes the joint states `gap` seconds of sim time later. That is the
CI failure of tests/test_fault_graph.py (the arm held 0.5 m off, and never at rest before the
next load): a control that started while the arm still coasted held the pose of its first
measurement and pulled the arm back to it (1.8 m of pivot travel at gap 0.05 s, measured before
the fix). Whatever the gap, the arm must end where the brakes stopped it, and stay there.
"""
from excavator_control.defaults import Defaults
from excavator_control.follower import DIMS, FollowerConfig, validate
from excavator_control.pid import PidGains
from excavator_control.supervisor import Supervisor, SupervisorConfig
from excavator_control.teleop_reference import TeleopConfig
from excavator_sim.scene import Scene
import numpy as np
import pytest

D = Defaults('joint_controller')
GAINS = PidGains.from_lists(D.numbers('kp', 4), D.numbers('ki', 4), D.numbers('kd', 4),
                            D.numbers('i_limit', 4))
SUPERVISION = SupervisorConfig(D.number('watchdog_timeout'), D.number('estop_stop_time'),
                               D.number('estop_rest_speed'), D.number('settle_window'))
T_KILL = 1.8     # [s] of sim time: mid-swing, at 0.56 rad/s
HOLD_LIMIT = 0.05   # [m] the fault suite's: pivot motion while held


def supervisor(kin) -> Supervisor:
    return Supervisor(kin, GAINS, D.number('payload_kg'), TeleopConfig(), SUPERVISION)


def swing_plan(kin, q0, t_end: float = 3.0, swing: float = 1.4, n: int = 301):
    """A minimum-jerk swing of `swing` [rad] in t_end [s], the other joints still (checked)."""
    t = np.linspace(0.0, t_end, n)
    s = t / t_end
    q = np.tile(q0, (n, 1))
    q[:, 0] = q0[0] + swing * (10 * s**3 - 15 * s**4 + 6 * s**5)
    p = np.array([kin.fk(x) for x in q])
    v = np.gradient(p, t, axis=0)
    a = np.gradient(v, t, axis=0)
    verdict = validate(kin, list(DIMS), t, p.ravel(), v.ravel(), a.ravel(), q0, FollowerConfig())
    assert verdict.ok, verdict.reason
    return verdict


def run(kin, gap: float, t_end: float = 5.0):
    """Sim time, pivot [m] and the new control's statuses, sampled every joint state."""
    scene = Scene()
    per = max(1, round(0.01 / scene.model.opt.timestep))
    sup, restarted, planned = supervisor(kin), False, False
    times, pivots, said, commanded = [], [], [], []
    while scene.time < t_end:
        q, qd, _ = scene.joint_state()
        t = scene.time
        if not restarted and t >= T_KILL + gap:
            sup, restarted = supervisor(kin), True    # the new process
        if t < T_KILL or restarted:
            if not planned and sup.state == 'holding':
                assert sup.offer_plan('swing', t, swing_plan(kin, q), t).statuses[0].state == \
                    'executing'
                planned = True
            out = sup.joint_state(t, q, qd, t)
            if restarted:
                said += [(t, s.state, s.message) for s in out.statuses]
                if out.command is not None:
                    commanded.append(t)
            if out.command is not None:
                scene.set_command(out.command)
        times.append(t)
        pivots.append(kin.fk(q)[:3].copy())
        scene.step(per)
    return np.array(times), np.array(pivots), said, commanded


@pytest.mark.parametrize('gap', [0.05, 0.12, 0.22, 0.5])
def test_a_control_restarted_mid_swing_holds_the_arm_where_the_brakes_stopped_it(kin, gap):
    times, pivots, said, commanded = run(kin, gap)
    held = [s for s in said if s[1] == 'holding']
    assert held and 'came to rest' in held[0][2], said
    t_held = held[0][0]
    k = np.searchsorted(times, t_held)
    # From where control took hold to the end: the arm stays where the brakes stopped it.
    moved = float(np.linalg.norm(pivots[k:] - pivots[k], axis=1).max())
    stop = float(np.linalg.norm(pivots[-1] - pivots[np.searchsorted(times, T_KILL)]))
    print(f'\ngap {gap:.2f} s: held at {t_held:.2f} s, moved {moved * 100:.2f} cm after, stop '
          f'{stop:.2f} m; {said[0][1]}: {said[0][2][:80]}')
    assert moved <= HOLD_LIMIT, (gap, moved, said)
    # Until it holds, the new control commands nothing: the brakes have the arm.
    assert said[0][1] == 'idle' and commanded and min(commanded) >= t_held, said
