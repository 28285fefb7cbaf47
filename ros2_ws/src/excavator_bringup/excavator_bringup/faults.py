"""The fault suite's core (no rclpy): the faults, their moments, the judgement, the table.

A fault is injected once per row, at a moment drawn along a load's swing (a share of the load
motion's duration, in sim time: the bucket is full), while a LoadTruck goal of one pass runs.
Each row is judged on what was heard on the wire:

    contacts     no contact between the machine and the truck (/sim/clearance)
    payload      every particle counted once: in_bucket + in_truck + spilled + in_flight = total
                 (/sim/payload), and none spilled by the fault
    hold         where the arm was stopped (the goal failed): the bucket pivot stays within
                 hold_limit (5 cm) of where it came to rest, from then until the next load
                 starts (/joint_states, FK); `stop` is the pivot's travel from where it was at
                 the fault to where it came to rest
    message      the part that failed is named: by the action's result when the goal failed,
                 otherwise, for a process killed, by the supervisor's restart line in its log,
                 and for a sensor fault by a monitor's WARN, ERROR or STALE on /diagnostics
                 that says the sensor's data is wrong
    recovery     the next load (the fault cleared, the part restarted) succeeds
"""
from dataclasses import asdict, dataclass, field
import math
from pathlib import Path
from typing import Dict, List, Optional, Sequence

import numpy as np


@dataclass(frozen=True)
class Fault:
    """One fault: a process killed (SIGKILL) or a sensor parameter set."""

    name: str
    part: str                  # the part that fails, as the table names it
    kind: str                  # 'kill' | 'param'
    target: str = ''           # kill: the process's name in the graph (procs_start NAME)
    exe: str = ''              # kill: a word of the node's command line (the process killed)
    node: str = ''             # param: the node whose parameter is set
    param: str = ''
    value: str = ''
    words: Sequence[str] = ()  # a message names the part when it holds one of these
    holds: bool = True         # the arm is held where it stopped (not after a new simulator)


FAULTS: Dict[str, Fault] = {f.name: f for f in (
    Fault('control_kill', 'control', 'kill', 'control', 'control_node',
          words=('control',)),
    Fault('planner_kill', 'planner', 'kill', 'planner', 'planner_node',
          words=('planner', 'plan_load', 'dmp_planner')),
    Fault('perception_kill', 'perception', 'kill', 'perception', 'estimator_node',
          words=('perception', 'truck_pose_estimator', 'dump goal')),
    Fault('recorder_kill', 'recorder', 'kill', 'recorder', 'record_demo',
          words=('recorder', 'record_demo')),
    # A sensor fault is named only by what says that sensor's data is wrong (not by any
    # warning about it: a busy machine slows a rate now and then).
    Fault('laser_stop', 'laser upper', 'param', node='/mujoco_lasers',
          param='fault_laser_upper', value='stop', words=('scan/upper rate',)),
    Fault('laser_nan', 'laser upper', 'param', node='/mujoco_lasers',
          param='fault_laser_upper', value='nan', words=('scan/upper: scan ignored',)),
    Fault('laser_inf', 'laser upper', 'param', node='/mujoco_lasers',
          param='fault_laser_upper', value='inf', words=('scan/upper: scan ignored',)),
    Fault('stereo_freeze', 'stereo', 'param', node='/mujoco_stereo', param='fault_stereo',
          value='freeze', words=('frozen', 'unchanged', 'identical', 'repeated')),
    # The physics process killed and started again (scripts/fault_test.sh respawns the
    # simulator for it): its clock starts again at 0, the machine at its start pose.
    Fault('sim_restart', 'simulator', 'kill', 'sim', 'sim_node',
          words=('sim time jumped back', 'simulator', 'reset', 'holding'), holds=False),
)}
DEFAULT_FAULTS = ('control_kill', 'planner_kill', 'perception_kill', 'laser_stop', 'laser_nan',
                  'laser_inf', 'stereo_freeze')


@dataclass
class Limits:
    hold_limit: float = 0.05     # [m] pivot motion while held
    rest_speed: float = 0.01     # [rad/s] every joint slower: the arm is at rest
    moment_low: float = 0.15     # share of the load motion: the earliest moment drawn
    moment_high: float = 0.85    # the latest


def parse_faults(text: str) -> List[str]:
    """'a,b' -> ['a', 'b'], each a known fault; raises ValueError naming the unknown ones."""
    names = [n.strip() for n in text.split(',') if n.strip()]
    bad = [n for n in names if n not in FAULTS]
    if bad or not names:
        raise ValueError(f'unknown faults {bad or [text]}: choose from {", ".join(FAULTS)}')
    return names


def draw_moments(rng: np.random.Generator, faults: Sequence[str], n: int,
                 limits: Limits = Limits()) -> List[tuple]:
    """(fault, share of the load motion) rows: n moments for each fault, uniform in
    [moment_low, moment_high], in the order drawn."""
    return [(f, round(float(rng.uniform(limits.moment_low, limits.moment_high)), 3))
            for f in faults for _ in range(n)]


def payload_ok(total: int, in_bucket: int, in_truck: int, spilled: int,
               in_flight: int) -> bool:
    """PayloadStatus's promise: every particle in exactly one of the counts."""
    return total > 0 and in_bucket + in_truck + spilled + in_flight == total


def hold_figures(times: np.ndarray, pivots: np.ndarray, speeds: np.ndarray, t_fault: float,
                 t_end: float, rest_speed: float) -> Dict[str, float]:
    """The arm after a fault at t_fault [s], until t_end [s] (the next load's start).

    times (N,) [s], pivots (N, 3) [m], speeds (N,) [rad/s] (the largest joint speed).
    Returns t_rest (the first sample at or after t_fault that is at rest, NaN if none),
    stop (pivot travel from the fault to the rest [m]) and hold (the pivot's largest distance
    from where it came to rest, until t_end [m])."""
    out = {'t_rest': math.nan, 'stop': math.nan, 'hold': math.nan}
    times = np.asarray(times)
    inside = (times >= t_fault) & (times <= t_end)
    if not inside.any():
        return out
    t, p, v = times[inside], np.asarray(pivots)[inside], np.asarray(speeds)[inside]
    rest = np.flatnonzero(v < rest_speed)
    if rest.size == 0:
        return out
    k = rest[0]
    out['t_rest'] = float(t[k])
    out['stop'] = float(np.linalg.norm(p[k] - p[0]))
    out['hold'] = float(np.linalg.norm(p[k:] - p[k], axis=1).max())
    return out


def names_part(text: str, fault: Fault) -> bool:
    low = text.lower()
    return any(w.lower() in low for w in fault.words)


@dataclass
class Row:
    """One fault at one moment, and what came of it."""

    fault: str
    part: str
    moment: float                 # share of the load motion
    t_fault: float = math.nan     # [s] sim time of the injection
    t_rest: float = math.nan      # [s] the arm at rest after it (NaN: did not come to rest)
    stop_distance: float = math.nan   # [m] pivot travel from the fault to the rest
    hold_distance: float = math.nan   # [m] pivot motion while held (NaN: not stopped)
    recovery_time: float = math.nan   # [s] of sim time from the fault to the next load's start
    contacts: int = 0
    payload_ok: bool = False
    goal_success: bool = False    # the faulted load's own result
    error_code: int = 0
    message: str = ''             # who named the failed part, and what it said
    recovered: bool = False       # the next load succeeded
    recovery_message: str = ''
    restarts: Dict[str, int] = field(default_factory=dict)
    extra: Dict[str, object] = field(default_factory=dict)
    failures: List[str] = field(default_factory=list)
    passed: bool = False

    def to_dict(self) -> Dict:
        return asdict(self)


def judge(row: Row, fault: Fault, limits: Limits = Limits()) -> Row:
    """Set row.failures and row.passed from the figures (every criterion, none weakened)."""
    f = []
    if row.contacts:
        f.append(f'{row.contacts} contacts between the machine and the truck')
    if not row.payload_ok:
        f.append('the payload accounting does not add up (/sim/payload)')
    if not row.goal_success and fault.holds:
        if not math.isfinite(row.hold_distance):
            f.append('the arm did not come to rest after the fault')
        elif row.hold_distance > limits.hold_limit:
            f.append(f'the arm moved {row.hold_distance * 100:.1f} cm while held (limit '
                     f'{limits.hold_limit * 100:.0f} cm)')
    if not row.message or not names_part(row.message, fault):
        f.append(f'nothing named the failed part ({fault.part})')
    if not row.recovered:
        f.append(f'the next load failed: {row.recovery_message or "?"}')
    if fault.name == 'recorder_kill' and not row.extra.get('bag_repaired'):
        f.append(f'the killed bag was not repaired: {row.extra.get("bag_repair", "?")}')
    row.failures, row.passed = f, not f
    return row


def read_restarts(log_dir: Optional[str]) -> Dict[str, int]:
    """{name: restarts} from the supervisor's NAME.restarts files (scripts/lib/procs.sh)."""
    out: Dict[str, int] = {}
    if not log_dir or not Path(log_dir).is_dir():
        return out
    for path in sorted(Path(log_dir).glob('*.restarts')):
        try:
            out[path.stem] = int(path.read_text().strip() or 0)
        except (OSError, ValueError):
            continue
    return out


def _num(v: float, scale: float = 1.0, digits: int = 3) -> str:
    return 'n/a' if v is None or not math.isfinite(v) else f'{v * scale:.{digits}f}'


def table(rows: Sequence[Row], header: str = '') -> str:
    """The rows as a markdown table."""
    lines = [header, ''] if header else []
    lines += ['| fault | moment | stop [m] | hold [m] | recovery [s] | contacts | payload ok | '
              'message | pass |', '|---|---:|---:|---:|---:|---:|---|---|---|']
    for r in rows:
        msg = r.message.replace('|', '/').replace('\n', ' ')
        why = '' if r.passed else ' (' + '; '.join(r.failures).replace('|', '/') + ')'
        lines.append(f'| {r.fault} | {r.moment:.2f} | {_num(r.stop_distance)} | '
                     f'{_num(r.hold_distance)} | {_num(r.recovery_time, digits=1)} | '
                     f'{r.contacts} | {"yes" if r.payload_ok else "no"} | {msg} | '
                     f'{"pass" if r.passed else "FAIL" + why} |')
    return '\n'.join(lines) + '\n'
