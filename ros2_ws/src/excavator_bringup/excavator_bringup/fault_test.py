"""The fault suite's client: faults injected mid-swing into the running graph, judged.

    fault_test --out DIR [--faults a,b,...] [--moments N] [--seed S] [--log-dir DIR]
               [--recover-from start|held]

The graph must be running with its supervisor (scripts/fault_test.sh starts it: every node but
the simulator is respawned when it dies, and $PROCS_LOG_DIR holds each one's pid and restart
count). For each fault and each of N moments (a share of the load motion's duration, drawn from
the seed): the simulator is reset (full bucket), a LoadTruck goal of one pass is sent, and when
control's progress along the load motion reaches the moment the fault is injected (a process
SIGKILLed, or a sensor fault set through the simulator's parameters). Once the goal has ended,
the fault is cleared (the parameter set back to none, or the killed part waited for until its
respawn is up), and the next load is sent: by default after a reset (the arm at the start of
a cycle, a full bucket: the graph must work again), with --recover-from held from where the arm
was held (the load then plans its return to that pose). The criteria are faults.py's. Writes
fault_table.md and fault_table.json into DIR after every row.
"""
import argparse
import json
import math
import os
from pathlib import Path
import signal
import subprocess
import sys
import threading
import time
from typing import Dict, List, Optional

from diagnostic_msgs.msg import DiagnosticArray
from excavator_common.qos import reliable
from excavator_common.timeutil import stamp_s
from excavator_interfaces.msg import Clearance, ControlStatus, PayloadStatus
from excavator_interfaces.srv import ListPrimitives
import numpy as np
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from sensor_msgs.msg import JointState

from . import faults as F
from .evaluate import load_runner, seeded

ROOT = Path(os.environ.get('EXCAVATOR_ROOT', Path(__file__).resolve().parents[4]))
WALL_PATIENCE = 300.0   # [s] of wall time for a restarted part to come back (a hung run only)
HOLD_WATCH = 1.0        # [s] of sim time the held arm is watched before the next load


class Watch:
    """What the judgement needs, heard all along (not only during a load), thread-safe."""

    def __init__(self, node, kin, now):
        self.kin = kin
        self.now = now     # sim time [s] now (/clock)
        self.lock = threading.Lock()
        self.clear()
        deep = reliable(200)
        node.create_subscription(JointState, '/joint_states', self._on_joints, deep)
        node.create_subscription(Clearance, '/sim/clearance', self._on_clearance, deep)
        node.create_subscription(PayloadStatus, '/sim/payload', self._on_payload, deep)
        node.create_subscription(DiagnosticArray, '/diagnostics', self._on_diag, deep)
        node.create_subscription(ControlStatus, '/control/status', self._on_status, deep)

    def clear(self) -> None:
        with self.lock:
            self.joints: List[tuple] = []      # (t, pivot (3,), largest joint speed)
            self.contacts = 0
            self.min_clearance = math.inf
            self.payload_bad: List[str] = []
            self.payload: Optional[PayloadStatus] = None
            self.diag: List[tuple] = []        # (t, hardware_id, name, level, message)
            self.statuses: List[tuple] = []    # (wall time, state, message)

    def _fresh(self, t: float) -> bool:
        # A message of the time base before a reset is stamped later than the clock now.
        return t <= self.now() + 0.5

    def _on_joints(self, msg: JointState) -> None:
        t = stamp_s(msg.header.stamp)
        q = np.asarray(msg.position, dtype=float)
        qd = np.asarray(msg.velocity, dtype=float)
        if q.shape != (4,) or not self._fresh(t):
            return
        pivot = self.kin.fk(q)[:3]
        speed = float(np.abs(qd).max()) if qd.shape == (4,) else math.inf
        with self.lock:
            self.joints.append((t, pivot, speed))

    def _on_clearance(self, msg: Clearance) -> None:
        with self.lock:
            if self._fresh(stamp_s(msg.header.stamp)):
                self.contacts = max(self.contacts, int(msg.machine_truck_contacts))
                self.min_clearance = min(self.min_clearance, float(msg.bucket_truck),
                                         float(msg.arm_truck))

    def _on_payload(self, msg: PayloadStatus) -> None:
        ok = F.payload_ok(msg.total, msg.in_bucket, msg.in_truck, msg.spilled, msg.in_flight)
        with self.lock:
            self.payload = msg
            if not ok and len(self.payload_bad) < 5:
                self.payload_bad.append(f'{stamp_s(msg.header.stamp):.2f} s: total '
                                        f'{msg.total}, bucket {msg.in_bucket}, truck '
                                        f'{msg.in_truck}, spilled {msg.spilled}, flight '
                                        f'{msg.in_flight}')

    def _on_diag(self, msg: DiagnosticArray) -> None:
        now = self.now()
        with self.lock:
            for s in msg.status:
                level = s.level if isinstance(s.level, int) else s.level[0]
                # A monitor's WARN, ERROR or STALE (no input in its window: a silent sensor).
                if level in (1, 2, 3) and ': ' in s.name:
                    self.diag.append((now, s.hardware_id, s.name, level, s.message))

    def _on_status(self, msg: ControlStatus) -> None:
        with self.lock:
            self.statuses.append((time.monotonic(), msg.state, msg.message))

    def arm(self):
        with self.lock:
            rows = list(self.joints)
        if not rows:
            return np.zeros(0), np.zeros((0, 3)), np.zeros(0)
        return (np.array([r[0] for r in rows]), np.vstack([r[1] for r in rows]),
                np.array([r[2] for r in rows]))


def descendants(root: int) -> List[int]:
    """root and every process below it (from /proc's parent links)."""
    children: Dict[int, List[int]] = {}
    for entry in Path('/proc').iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / 'stat').read_text().rsplit(')', 1)[1].split()[1])
        except (OSError, IndexError, ValueError):
            continue
        children.setdefault(ppid, []).append(int(entry.name))
    out, todo = [], [root]
    while todo:
        pid = todo.pop()
        out.append(pid)
        todo.extend(children.get(pid, []))
    return out


def cmdline(pid: int) -> str:
    try:
        return Path(f'/proc/{pid}/cmdline').read_bytes().replace(b'\0', b' ').decode()
    except OSError:
        return ''


class FaultTest:
    def __init__(self, node, runner, log_dir: Path, out: Path, limits: F.Limits,
                 recover_from: str = 'start'):
        self.node, self.runner, self.log_dir, self.out = node, runner, log_dir, out
        self.recover_from = recover_from
        self.limits = limits
        self.watch = Watch(node, runner.kin, runner.sim_now)
        self.param_clients: Dict[str, object] = {}

    def log(self, text: str) -> None:
        print(text, flush=True)

    # --- injection ------------------------------------------------------------------------
    def kill(self, fault: F.Fault) -> str:
        pidfile = self.log_dir / f'{fault.target}.pid'
        try:
            top = int(pidfile.read_text().strip())
        except (OSError, ValueError):
            return f'no pid in {pidfile}'
        victims = [p for p in descendants(top) if fault.exe in cmdline(p)]
        if not victims:
            return f'no process of {fault.exe} under {top}'
        for pid in victims:
            os.kill(pid, signal.SIGKILL)
        return f'SIGKILL {fault.exe} (pid {", ".join(map(str, victims))})'

    def set_param(self, node: str, name: str, value: str) -> str:
        client = self.param_clients.get(node)
        if client is None:
            client = self.param_clients[node] = self.node.create_client(
                SetParameters, f'{node}/set_parameters')
        if not client.wait_for_service(timeout_sec=30.0):
            return f'{node}/set_parameters is not available'
        req = SetParameters.Request(parameters=[Parameter(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_STRING, string_value=value))])
        res = client.call(req, timeout_sec=30.0)
        if res is None or not res.results or not res.results[0].successful:
            return f'{node} refused {name} := {value}: ' + \
                (res.results[0].reason if res and res.results else 'no answer')
        return f'{node} {name} := {value}'

    def inject(self, fault: F.Fault) -> str:
        if fault.kind == 'kill':
            return self.kill(fault)
        return self.set_param(fault.node, fault.param, fault.value)

    # --- the part back --------------------------------------------------------------------
    def restarts(self) -> Dict[str, int]:
        return F.read_restarts(str(self.log_dir))

    def wait_back(self, fault: F.Fault, before: Dict[str, int], t_kill_wall: float) -> str:
        """Clear the fault, or wait until the killed part is up again; says what was seen."""
        if fault.kind == 'param':
            return self.set_param(fault.node, fault.param, 'none')
        deadline = time.monotonic() + WALL_PATIENCE
        while time.monotonic() < deadline and \
                self.restarts().get(fault.target, 0) <= before.get(fault.target, 0):
            time.sleep(0.1)
        if self.restarts().get(fault.target, 0) <= before.get(fault.target, 0):
            return f'{fault.target} was not restarted'
        if fault.name == 'control_kill':
            while time.monotonic() < deadline:
                with self.watch.lock:
                    seen = [s for s in self.watch.statuses if s[0] > t_kill_wall
                            and s[1] == 'holding']
                if seen:
                    # The hold is judged over HOLD_WATCH of sim time, not only up to the status.
                    t0 = self.runner.sim_now()
                    self.runner.wait_sim(lambda: False, HOLD_WATCH, WALL_PATIENCE)
                    return (f'control back: {seen[0][2]} (watched {self.runner.sim_now() - t0:.1f}'
                            ' s of sim time holding)')
                time.sleep(0.1)
            return 'control restarted but never said holding'
        if fault.name == 'planner_kill':
            while time.monotonic() < deadline:
                try:
                    names = self.runner.call(ListPrimitives, '/dmp_planner/list_primitives',
                                             ListPrimitives.Request()).names
                    return f'planner back: {len(names)} primitives'
                except RuntimeError:
                    time.sleep(0.5)
            return 'the planner did not answer list_primitives'
        if fault.name == 'perception_kill':
            t0 = self.runner.sim_now()
            ok = self.runner.wait_sim(lambda: self.runner.obs.goal is not None and stamp_s(
                self.runner.obs.goal.header.stamp) > t0, 120.0, WALL_PATIENCE)
            return 'perception back: a fresh dump goal' if ok else \
                'perception restarted but published no fresh dump goal'
        if fault.name == 'sim_restart':
            ok = self.runner.wait_sim(lambda: any(
                s[0] > t_kill_wall and s[1] == 'holding' for s in list(self.watch.statuses)),
                60.0, WALL_PATIENCE)
            return 'the simulator is back (control holds on its new clock)' if ok else \
                'the simulator restarted, but control did not say holding'
        return f'{fault.target} restarted'

    # --- one row --------------------------------------------------------------------------
    def row(self, name: str, moment: float) -> F.Row:
        fault = F.FAULTS[name]
        row = F.Row(name, fault.part, moment)
        runner, watch = self.runner, self.watch
        runner.reset()
        watch.clear()
        before = self.restarts()
        bags_before = set(self._bags())
        fired = threading.Event()
        done = threading.Event()
        info: Dict[str, object] = {}

        def trigger() -> None:
            plan = None
            while not done.is_set():
                with runner.obs.lock:
                    st = runner.obs.status
                if st is not None and st.code == ControlStatus.EXECUTING:
                    key = (st.trajectory_stamp.sec, st.trajectory_stamp.nanosec)
                    plan = plan or key   # the goal's first motion: the load
                    if key == plan and st.progress >= moment:
                        info['t'] = runner.sim_now()
                        info['wall'] = time.monotonic()
                        info['bag'] = max(self._bags(), default=None)
                        info['what'] = self.inject(fault)
                        fired.set()
                        return
                time.sleep(0.005)
        thread = threading.Thread(target=trigger, daemon=True)
        thread.start()
        m = runner.run()
        done.set()
        thread.join(timeout=5.0)
        if not fired.is_set():
            row.failures = ['the fault was never injected (the load motion did not reach the '
                            f'moment): {"; ".join(m.reasons)}']
            row.message = m.task.get('message', '') if m.task else ''
            return row
        row.t_fault = float(info['t'])
        row.extra['injected'] = info['what']
        row.goal_success = bool(m.task.get('success')) if m.task else False
        row.error_code = int(m.task.get('error_code', -1)) if m.task else -1
        result = m.task.get('message', '') if m.task else '; '.join(m.reasons)
        self.log(f'[fault] {name} at {moment:.2f} of the load ({row.t_fault:.2f} s): '
                 f'{info["what"]}; the goal: {"succeeded" if row.goal_success else "failed"}: '
                 f'{result}')
        back = self.wait_back(fault, before, float(info['wall']))
        row.extra['back'] = back
        self.log(f'[fault] {back}')
        if fault.name == 'recorder_kill':
            self._repair(row, info.get('bag'), bags_before)
        t_next = runner.sim_now()
        times, pivots, speeds = watch.arm()
        self._write_arm(row, times, pivots, speeds, t_next)
        if not row.goal_success and fault.holds:
            h = F.hold_figures(times, pivots, speeds, row.t_fault, t_next,
                               self.limits.rest_speed)
            row.t_rest, row.stop_distance, row.hold_distance = h['t_rest'], h['stop'], h['hold']
        row.message = self._message(fault, row, result, float(info['t']))
        row.recovery_time = t_next - row.t_fault
        if t_next < row.t_fault:   # a new simulator: its clock began at 0 (sim_restart)
            row.recovery_time = t_next
            row.extra['recovery_clock'] = "the new simulator's, from 0"
        row.extra['recover_from'] = self.recover_from
        if self.recover_from == 'start':
            runner.reset()
        again = runner.run()
        row.recovered = bool(again.task.get('success')) if again.task else False
        row.recovery_message = again.task.get('message', '') if again.task else \
            '; '.join(again.reasons)
        self.log(f'[fault] the next load: {"succeeded" if row.recovered else "failed"}: '
                 f'{row.recovery_message}')
        with watch.lock:
            row.contacts = watch.contacts
            row.extra['least_clearance'] = watch.min_clearance
            row.payload_ok = not watch.payload_bad and watch.payload is not None
            if watch.payload_bad:
                row.extra['payload'] = watch.payload_bad
            p = watch.payload
            if p is not None:
                row.extra['payload_end'] = {'total': p.total, 'in_bucket': p.in_bucket,
                                            'in_truck': p.in_truck, 'spilled': p.spilled,
                                            'in_flight': p.in_flight}
        row.restarts = self.restarts()
        return F.judge(row, fault, self.limits)

    def _write_arm(self, row: F.Row, times, pivots, speeds, t_next: float) -> None:
        """arm/FAULT_MOMENT.csv: the pivot and the largest joint speed from 1 s before the
        fault to the next load's start (what the stop and hold figures are made of)."""
        keep = (times >= row.t_fault - 1.0) & (times <= max(t_next, row.t_fault))
        folder = self.out / 'arm'
        folder.mkdir(exist_ok=True)
        lines = ['t_s,pivot_x_m,pivot_y_m,pivot_z_m,max_joint_speed_rad_s']
        lines += [f'{t:.3f},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f},{v:.4f}'
                  for t, p, v in zip(times[keep], pivots[keep], speeds[keep])]
        path = folder / f'{row.fault}_{row.moment:.3f}.csv'
        path.write_text('\n'.join(lines) + '\n')
        row.extra['arm_trace'] = str(path.relative_to(self.out))

    def _message(self, fault: F.Fault, row: F.Row, result: str, t_fault: float) -> str:
        """Who named the failed part: the result, /diagnostics, or the supervisor's log."""
        if not row.goal_success and F.names_part(result, fault):
            return f'result: {result}'
        if fault.kind == 'param':
            with self.watch.lock:
                diag = [d for d in self.watch.diag if d[0] >= t_fault - 0.1]
            for _, node, name, level, text in diag:
                if F.names_part(f'{name} {text}', fault):
                    return f'/diagnostics {("WARN", "ERROR", "STALE")[level - 1]} {name}: {text}'
        else:
            log = self.log_dir / f'{fault.target}.log'
            try:
                lines = [ln for ln in log.read_text(errors='replace').splitlines()
                         if ln.startswith(f'[procs] {fault.target} exited')]
            except OSError:
                lines = []
            if lines:
                return f'supervisor: {lines[-1][len("[procs] "):]}'
        return f'result: {result}' if result else ''

    def _bags(self) -> List[str]:
        bags = self.out / 'bags'
        return sorted(str(p) for p in bags.iterdir()) if bags.is_dir() else []

    def _repair(self, row: F.Row, bag: Optional[str], before) -> None:
        if not bag:
            row.extra['bag_repair'] = 'no bag was being recorded'
            return
        done = subprocess.run([str(ROOT / 'scripts' / 'bag_repair.sh'), bag],
                              capture_output=True, text=True)
        row.extra['bag_repaired'] = done.returncode == 0
        row.extra['bag_repair'] = (done.stdout + done.stderr).strip()[-300:]
        row.extra['new_bags'] = sorted(set(self._bags()) - set(before) - {bag})


def write(out: Path, rows: List[F.Row], seed: int, faults: List[str], n: int) -> str:
    ok = sum(r.passed for r in rows)
    header = (f'# Fault suite: {len(rows)} rows, seed {seed}\n\n{ok} of {len(rows)} passed. '
              f'Reproduce: scripts/fault_test.sh --faults {",".join(faults)} --moments {n} '
              f'--seed {seed}')
    text = F.table(rows, header)
    (out / 'fault_table.md').write_text(text)
    (out / 'fault_table.json').write_text(json.dumps(
        {'seed': seed, 'faults': faults, 'moments': n, 'rows': [r.to_dict() for r in rows]},
        indent=1, default=str))
    return text


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--out', required=True, help='output folder')
    ap.add_argument('--faults', default=','.join(F.DEFAULT_FAULTS),
                    help=f'comma-separated, of: {", ".join(F.FAULTS)}')
    ap.add_argument('--moments', type=int, default=1, help='moments per fault')
    ap.add_argument('--seed', type=int, default=None)
    ap.add_argument('--log-dir', default=os.environ.get('PROCS_LOG_DIR', ''),
                    help="the supervisor's folder (pids, restarts; default $PROCS_LOG_DIR)")
    ap.add_argument('--recover-from', choices=('start', 'held'), default='start',
                    help='the next load after a reset (start) or from where the arm was held')
    ns = ap.parse_args(argv)
    try:
        names = F.parse_faults(ns.faults)
    except ValueError as exc:
        ap.error(str(exc))
    if not ns.log_dir:
        ap.error('--log-dir (or PROCS_LOG_DIR) is needed: the pids and restarts of the graph')
    out = Path(ns.out)
    out.mkdir(parents=True, exist_ok=True)
    seed, rng = seeded(ns.seed, 'faults', len(names) * ns.moments)
    plan = F.draw_moments(rng, names, ns.moments)
    rows: List[F.Row] = []
    with load_runner('fault_test') as (node, runner):
        test = FaultTest(node, runner, Path(ns.log_dir), out, F.Limits(), ns.recover_from)
        for name, moment in plan:
            test.log(f'[faults] {len(rows) + 1}/{len(plan)}: {name} at {moment:.2f} of the '
                     'load motion')
            try:
                row = test.row(name, moment)
            except RuntimeError as exc:   # a service of the graph that never came back
                row = F.Row(name, F.FAULTS[name].part, moment, failures=[str(exc)])
            rows.append(row)
            test.log(f'[faults] {name}: {"pass" if row.passed else "FAIL"} '
                     f'{"; ".join(row.failures)}')
            write(out, rows, seed, names, ns.moments)
    text = write(out, rows, seed, names, ns.moments)
    print('\n' + text, flush=True)
    return 0 if rows and all(r.passed for r in rows) else 1


if __name__ == '__main__':
    sys.exit(main())
