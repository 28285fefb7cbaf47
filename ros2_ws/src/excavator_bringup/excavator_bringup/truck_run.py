"""The whole truck over the running graph: one LoadTruck goal with dig, observed and measured.

The autonomy fills the truck (excavator_task's load_truck node, from perception's pile and bed
maps); this module sends the goal, prints the feedback pass by pass, and measures the job from
the wire, the simulator's ground truth (/sim/soil, /sim/clearance) included, which the task
never reads.

The truck's rated payload: RATED_PAYLOAD_KG, a 26 t GVW three-axle (6x4) rigid tipper (the
model's truck: three axles, bed 5.2 x 2.3 x 1.05 m inside, 12.6 m^3 struck). DAF's UK marketing
manager gives such a truck's payload as 14 to 15 t, against 19 to 20 t for a 32 t four-axle
one (Transport Engineer, "The little loader", 9 July 2020,
http://www.transportengineer.org.uk/transport-engineer-features/three-axle-tippers/228745/).
15 t of loose soil at 1600 kg/m^3 is 9.4 m^3: it fits the bed below its walls' top.
"""
from dataclasses import dataclass, field
import math
import statistics
import threading
import time
from typing import Dict, List, Optional

from excavator_common.qos import reliable, SENSOR
from excavator_common.spin import in_executor
from excavator_interfaces.action import LoadTruck
from excavator_interfaces.msg import SoilStatus
import numpy as np
from std_msgs.msg import Float64MultiArray

from .load_run import LoadRunner, STEPS

RATED_PAYLOAD_KG = 15000.0   # [kg] see the module
NOMINAL_BUCKET_KG = 1600.0   # [kg] 1.0 m^3 of loose soil at 1600 kg/m^3 (SAE heaped 1.15 m^3)
TAGS = {LoadTruck.Feedback.PHASE_PERCEIVE: 'perception', LoadTruck.Feedback.PHASE_LOAD: 'load',
        LoadTruck.Feedback.PHASE_DUMP: 'dump', LoadTruck.Feedback.PHASE_RETURN: 'return',
        LoadTruck.Feedback.PHASE_PASS_DONE: 'pass', LoadTruck.Feedback.PHASE_STOPPING: 'stop',
        LoadTruck.Feedback.PHASE_DIG: 'dig', LoadTruck.Feedback.PHASE_APPROACH: 'approach'}


@dataclass
class TruckMetrics:
    """The whole job, by ground truth where it says so."""

    result: str = 'FAILED'
    success: bool = False
    passes: int = 0
    rated_payload_kg: float = RATED_PAYLOAD_KG
    truck_payload_kg: float = math.nan      # /sim/soil
    spilled_kg: float = math.nan            # /sim/soil
    dug_kg: float = math.nan                # /sim/soil
    load_centre_offset_m: float = math.nan  # /sim/soil
    cycle_times: List[float] = field(default_factory=list)   # [s] per pass, dig to return
    cycle_time_median_s: float = math.nan
    productivity_t_per_h: float = math.nan  # t in the truck / the job's sim time
    job_time_s: float = math.nan            # [s] sim time, the goal's start to its end
    contacts: int = 0                       # machine-truck, /sim/clearance
    least_clearance: float = math.inf       # [m] bucket-truck
    cycle_time_s: float = math.nan          # [s] median of the passes' load + dump + return
    cycle_bound_s: float = math.nan         # [s] and of the limits' least time for them
    fills_kg: List[float] = field(default_factory=list)   # [kg] in the bucket after each dig
    fill_targets_kg: List[float] = field(default_factory=list)
    fill_predicted_kg: List[float] = field(default_factory=list)
    bed_perceived_kg: List[float] = field(default_factory=list)
    # /sim/soil's spill, by the task's phase when it came to rest (a particle counts as spilled
    # once at rest: about 0.3 s after it lands)
    spilled_by_phase_kg: Dict[str, float] = field(default_factory=dict)
    weighed_kg: List[float] = field(default_factory=list)   # the task's, per load
    dig_times: List[float] = field(default_factory=list)
    message: str = ''
    reasons: List[str] = field(default_factory=list)

    def fill_factors(self) -> List[float]:
        return [f / NOMINAL_BUCKET_KG for f in self.fills_kg]


class TruckRunner(LoadRunner):
    """LoadRunner's graph plumbing, with the soil's ground truth and the whole truck's goal."""

    def __init__(self, node, *args, state_every: int = 10, **kwargs):
        super().__init__(node, *args, **kwargs)
        self.soil: Optional[SoilStatus] = None
        self._soil_lock = threading.Lock()
        node.create_subscription(SoilStatus, '/sim/soil', self._on_soil, reliable(50))
        # The video's frames: every state_every-th render state (1 Hz at 10 Hz), while the job
        # runs; a state with the soil's maps is about 80 kB.
        self._states: List[np.ndarray] = []
        self._state_count = 0
        self.state_every = state_every
        if state_every > 0:
            node.create_subscription(Float64MultiArray, '/mujoco_sim/state', self._on_state,
                                     SENSOR)

    def _on_state(self, msg) -> None:
        if not self.obs.recording:
            return
        self._state_count += 1
        if self._state_count % self.state_every == 0:
            with self._soil_lock:
                self._states.append(np.asarray(msg.data, dtype=float))

    def kept_states(self) -> List[np.ndarray]:
        with self._soil_lock:
            return list(self._states)

    def _on_soil(self, msg: SoilStatus) -> None:
        with self._soil_lock:
            self.soil = msg

    def soil_now(self) -> Optional[SoilStatus]:
        with self._soil_lock:
            return self.soil

    def ensure_dig(self, bags: Dict[str, str]) -> List[str]:
        """Learn the dig and the approach from their bags when the library lacks them."""
        from excavator_interfaces.srv import LearnFromBag, ListPrimitives
        have = set(self.call(ListPrimitives, '/dmp_planner/list_primitives',
                             ListPrimitives.Request()).names)
        learned = []
        for name, bag in bags.items():
            if name in have:
                continue
            res = self.call(LearnFromBag, '/dmp_planner/learn_from_bag',
                            LearnFromBag.Request(bag_path=str(bag), name=name, topic=''))
            if not res.success:
                raise RuntimeError(f'cannot learn {name}: {res.message}')
            self.log(f'[library] {res.message}')
            learned.append(name)
        return learned

    def run_truck(self, target_kg: float = RATED_PAYLOAD_KG) -> TruckMetrics:
        cfg = self.config
        m = TruckMetrics(rated_payload_kg=target_kg)
        if not self.action.wait_for_server(timeout_sec=cfg.service_timeout):
            m.reasons.append('the action /excavator/load_truck is not available: is the task '
                             'node running (scripts/start_task.sh)?')
            return m
        with self.obs.lock:
            self._feedback = []
        self.obs.start()
        t0 = self.sim_now()
        sent = in_executor(self.node, self.action.send_goal_async,
                           LoadTruck.Goal(dig=True, target_mass_kg=float(target_kg)),
                           feedback_callback=self._on_feedback)
        if not self._wait_future(sent, cfg.service_timeout) or not sent.result().accepted:
            m.reasons.append('the action /excavator/load_truck did not accept the goal')
            return m
        handle = sent.result()
        done = in_executor(self.node, handle.get_result_async)
        most = math.ceil(target_kg / NOMINAL_BUCKET_KG) + 1
        bound = cfg.goal_timeout + most * (4.0 * cfg.motion_timeout + 30.0)
        seen = {'text': None, 'phase': None, 'spilled': 0.0}
        try:
            finished = self.wait_sim(lambda: self._show_truck(seen, m) or done.done(), bound,
                                     wall_timeout=3600.0)
        except KeyboardInterrupt:
            in_executor(self.node, handle.cancel_goal_async)
            raise
        if not finished:
            self.log(f'[task] no result within {bound:.0f} s of sim time: canceling the goal')
            in_executor(self.node, handle.cancel_goal_async)
            self._wait_future(done, cfg.service_timeout)
        self._show_truck(seen, m)
        t_end = self.sim_now()
        # The last particles settle and merge before the accounts are read.
        self.wait_sim(lambda: self.sim_now() - t_end >= 2.0, 10.0)
        self.obs.stop()
        if not done.done():
            m.reasons.append(f'no result from /excavator/load_truck within {bound:.0f} s of sim '
                             'time')
            return self._measure(m, t0, t_end)
        res = done.result().result
        m.message = res.message
        m.passes = int(res.passes)
        m.cycle_times = [float(v) for v in res.cycle_times]
        m.dig_times = [float(v) for v in res.dig_times]
        m.fill_targets_kg = [float(v) for v in res.dig_fills_kg]
        m.fill_predicted_kg = [float(v) for v in res.dig_predicted_kg]
        m.bed_perceived_kg = [float(v) for v in res.bed_masses_kg]
        m.weighed_kg = [float(v) for v in res.weighed_kg]
        if m.cycle_times:
            m.cycle_time_median_s = statistics.median(m.cycle_times)
            loads = [c - d for c, d in zip(m.cycle_times, m.dig_times)]
            m.cycle_time_s = statistics.median(loads) if loads else math.nan
            bounds = [b for b in res.cycle_bounds if math.isfinite(b)]
            m.cycle_bound_s = statistics.median(bounds) if bounds else math.nan
        if not res.success:
            m.reasons.append(f'load_truck ({STEPS.get(res.error_code, "task")}): '
                             f'{res.message}')
        self.log(f'[task] {"succeeded" if res.success else "failed"}: {res.message}')
        return self._measure(m, t0, t_end, bool(res.success))

    def _measure(self, m: TruckMetrics, t0: float, t_end: float,
                 task_ok: bool = False) -> TruckMetrics:
        soil = self.soil_now()
        with self.obs.lock:
            c = dict(self.obs.clearance)
        m.contacts = int(c['contacts'])
        m.least_clearance = float(c['bucket'])
        m.job_time_s = t_end - t0
        if soil is not None:
            m.truck_payload_kg = soil.truck_kg
            m.spilled_kg = soil.spilled_kg
            m.dug_kg = soil.dug_kg
            m.load_centre_offset_m = soil.truck_centre_offset_m
            if m.job_time_s > 0.0:
                m.productivity_t_per_h = soil.truck_kg / 1000.0 / (m.job_time_s / 3600.0)
        else:
            m.reasons.append('no /sim/soil: is the simulator running with the pile?')
        judge_truck(m, task_ok)
        return m

    def _show_truck(self, seen: Dict, m: TruckMetrics) -> bool:
        """Print the feedback, a line per new text; at each dig's end keep the bucket's mass
        (/sim/soil: the fill, ground truth)."""
        with self.obs.lock:
            news, self._feedback = self._feedback, []
        for fb in news:
            soil = self.soil_now() if fb.phase != seen['phase'] else None
            if soil is not None:
                if seen['phase'] is not None:
                    name = TAGS.get(seen['phase'], str(seen['phase']))
                    m.spilled_by_phase_kg[name] = m.spilled_by_phase_kg.get(name, 0.0) + \
                        soil.spilled_kg - seen['spilled']
                seen['spilled'] = soil.spilled_kg
            if seen['phase'] == LoadTruck.Feedback.PHASE_DIG and \
                    fb.phase == LoadTruck.Feedback.PHASE_LOAD and soil is not None:
                m.fills_kg.append(soil.bucket_kg)
                self.log(f'[dig] the bucket holds {soil.bucket_kg:.0f} kg (fill factor '
                         f'{soil.bucket_kg / NOMINAL_BUCKET_KG:.2f}; /sim/soil)')
            seen['phase'] = fb.phase
            if fb.text == seen['text']:
                continue
            seen['text'] = fb.text
            tag = TAGS.get(fb.phase, fb.phase_name)
            self.log(f'[{tag}] pass {fb.pass_number}: {fb.text}')
        return False


@dataclass
class TruckThresholds:
    """What a filled truck must show (issue 12)."""

    fill_low: float = 0.95        # of the rated payload, at least
    fill_high: float = 1.05       # at most
    spill_share: float = 0.02     # of what was dug, at most
    centre_offset: float = 0.3    # [m] at most
    extra_passes: int = 1         # at most ceil(rated / nominal bucket) + this


def judge_truck(m: TruckMetrics, task_ok: bool,
                t: Optional[TruckThresholds] = None) -> None:
    t = t or TruckThresholds()
    why = list(m.reasons)
    rated = m.rated_payload_kg
    if math.isfinite(m.truck_payload_kg):
        share = m.truck_payload_kg / rated
        if not t.fill_low <= share <= t.fill_high:
            why.append(f'the truck holds {m.truck_payload_kg:.0f} kg, {100 * share:.1f} % of its '
                       f'rated {rated:.0f} kg (needs {100 * t.fill_low:.0f} to '
                       f'{100 * t.fill_high:.0f} %)')
    if math.isfinite(m.spilled_kg) and math.isfinite(m.dug_kg) and m.dug_kg > 0.0 and \
            m.spilled_kg > t.spill_share * m.dug_kg:
        why.append(f'{m.spilled_kg:.0f} kg spilled, {100 * m.spilled_kg / m.dug_kg:.1f} % of the '
                   f'{m.dug_kg:.0f} kg dug (at most {100 * t.spill_share:.0f} %)')
    if math.isfinite(m.load_centre_offset_m) and m.load_centre_offset_m > t.centre_offset:
        why.append(f"the load's centre is {m.load_centre_offset_m:.2f} m from the bed's "
                   f'(at most {t.centre_offset:g} m)')
    most = math.ceil(rated / NOMINAL_BUCKET_KG) + t.extra_passes
    if m.passes > most:
        why.append(f'{m.passes} passes, more than {most}')
    if m.contacts:
        why.append(f'{m.contacts} contacts between the machine and the truck')
    m.reasons = why
    m.success = task_ok and not why
    m.result = 'SUCCESS' if m.success else 'FAILED'


def summary_dict(m: TruckMetrics, wall: float) -> dict:
    def num(v):
        return None if isinstance(v, float) and not math.isfinite(v) else v
    ff = m.fill_factors()
    out = {
        'result': m.result, 'passes': m.passes,
        'truck_payload_kg': num(m.truck_payload_kg), 'rated_payload_kg': m.rated_payload_kg,
        'spilled_kg': num(m.spilled_kg), 'dug_kg': num(m.dug_kg),
        'load_centre_offset_m': num(m.load_centre_offset_m),
        'cycle_time_median_s': num(m.cycle_time_median_s),
        'productivity_t_per_h': num(m.productivity_t_per_h),
        'contacts': m.contacts, 'least_bucket_truck_clearance_m': num(m.least_clearance),
        'cycle_time_s': num(m.cycle_time_s), 'cycle_bound_s': num(m.cycle_bound_s),
        'job_time_s': num(m.job_time_s), 'wall_time_s': wall,
        'cycle_times_s': m.cycle_times, 'dig_times_s': m.dig_times,
        'fills_kg': m.fills_kg, 'fill_factors': ff,
        'fill_factor_median': statistics.median(ff) if ff else None,
        'fill_targets_kg': m.fill_targets_kg, 'fill_predicted_kg': m.fill_predicted_kg,
        'bed_perceived_kg': [num(v) for v in m.bed_perceived_kg],
        'weighed_kg': m.weighed_kg, 'weighed_total_kg': sum(m.weighed_kg),
        'spilled_by_phase_kg': m.spilled_by_phase_kg,
        'message': m.message, 'reasons': m.reasons}
    return out


def _by_phase(kg: Dict[str, float]) -> str:
    """' (by phase, at rest: dig +12, load +3 kg)', or '' if nothing moved."""
    parts = [f'{k} {v:+.0f}' for k, v in kg.items() if abs(v) > 0.5]
    return f' (by phase, at rest: {", ".join(parts)} kg)' if parts else ''


def summary_lines(m: TruckMetrics, wall: float) -> str:
    def f(v, digits=1, unit=''):
        return 'n/a' if v is None or (isinstance(v, float) and not math.isfinite(v)) \
            else f'{v:.{digits}f}{unit}'
    ff = m.fill_factors()
    lines = [
        f'result            {m.result}',
        f'passes            {m.passes}',
        f'truck payload     {f(m.truck_payload_kg, 0, " kg")} of the rated '
        f'{m.rated_payload_kg:.0f} kg ({f(100 * m.truck_payload_kg / m.rated_payload_kg, 1)} '
        '%; /sim/soil)',
        f'spilled           {f(m.spilled_kg, 0, " kg")} of {f(m.dug_kg, 0, " kg")} dug'
        + _by_phase(m.spilled_by_phase_kg),
        f'load centre       {f(m.load_centre_offset_m, 2, " m")} from the bed\'s centre',
        f'cycle             median {f(m.cycle_time_median_s, 1, " s")} a pass (dig to return), '
        f'load and return {f(m.cycle_time_s, 2, " s")} against the limits\' '
        f'{f(m.cycle_bound_s, 2, " s")}',
        f'productivity      {f(m.productivity_t_per_h, 1, " t/h")} ({f(m.job_time_s, 0, " s")} '
        f'of sim time, {wall:.0f} s of wall time)',
        'fill factor       ' + (
            f'median {statistics.median(ff):.2f}, {min(ff):.2f} to {max(ff):.2f} over '
            f'{len(ff)} digs' if ff else 'n/a'),
        f'contacts          {m.contacts} (machine-truck); least bucket-truck clearance '
        f'{f(m.least_clearance, 2, " m")}',
        f"the task's view   {sum(m.weighed_kg):.0f} kg weighed over {len(m.weighed_kg)} loads; "
        "the bed map's last "
        + (f'{m.bed_perceived_kg[-1]:.0f} kg' if m.bed_perceived_kg and
           math.isfinite(m.bed_perceived_kg[-1]) else 'n/a'),
    ]
    lines += [f'why               {r}' for r in m.reasons]
    return '\n'.join(lines)


def wall_now() -> float:
    return time.monotonic()
