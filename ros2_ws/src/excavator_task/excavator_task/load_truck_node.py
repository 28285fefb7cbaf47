"""The `load_truck` node: the action excavator/load_truck (excavator_interfaces/LoadTruck).

    ros2_ws/install/excavator_task/lib/excavator_task/load_truck --ros-args \
        --params-file .../share/excavator_task/config/load_truck.yaml

Only wiring: the phases and every decision are sequence.py's. This node gives a LoadSequence
what it hears (truck/load_goal and the maps from perception, control/status, joint_states for
the whole truck's weighing, sim time) and the answers of
the services it calls for it (dmp_planner/plan_load with execute, the joint_controller's
payload_kg through its set_parameters service, control/stop), and publishes its feedback, on
every change of phase and at feedback_rate [Hz of sim time]. It reads nothing of the simulator's
ground truth (/sim/*).

One goal at a time. A goal is refused with a reason in its result (accepted, then aborted at
once with error_code INVALID_GOAL or BUSY and a message), because the action protocol's own
refusal carries none: passes and target_mass_kg both 0, too many passes, an unknown primitive,
or another goal running. Canceling stops the arm through control/stop (brought to rest, then the
brakes hold until the next plan); the goal ends canceled once control has answered.
"""
import math
from typing import Any, List, Optional

from action_msgs.msg import GoalStatus
from excavator_common.diagnostics import Diagnostics
from excavator_common.params import declare, length_check, Param
from excavator_common.qos import LATCHED, latched, reliable
from excavator_common.spin import spin
from excavator_common.timeutil import now_s, stamp_s
from excavator_interfaces.action import LoadTruck
from excavator_interfaces.msg import ControlStatus, HeightMap, LoadGoal
from excavator_interfaces.srv import ListPrimitives, PlanLoad
import numpy as np
from rcl_interfaces.msg import Parameter, ParameterType, ParameterValue
from rcl_interfaces.srv import SetParameters
from rclpy.action import ActionServer, CancelResponse, GoalResponse
from rclpy.node import Node
from rclpy.task import Future
from sensor_msgs.msg import JointState
from std_srvs.srv import Trigger

from . import sequence as seq
from .sequence import JOINT_NAMES
from .whole_truck import MapState

# ControlStatus's constants by the supervisor's names of the states (the message's `code` is
# what is compared; its `state` string is for people).
CONTROL_STATES = {getattr(ControlStatus, name.upper()): name for name in (
    'idle', 'holding', 'executing', 'done', 'rejected', 'teleop', 'watchdog', 'estop',
    'stopped', 'protective')}
TERMINAL = (GoalStatus.STATUS_SUCCEEDED, GoalStatus.STATUS_ABORTED, GoalStatus.STATUS_CANCELED)


DISCOVERY_WAIT = 30.0  # [s] of wall time for a peer's service to be discovered


class LoadTruckNode(Node):
    """Serves excavator/load_truck with a LoadSequence per goal."""

    def __init__(self):
        super().__init__('load_truck')
        d = seq.TaskConfig()
        p = declare(self, [
            Param('full_bucket_kg', d.full_bucket_kg, "a full bucket's nominal mass: control's "
                  "payload_kg during the load, and what each dump adds to the bed's estimate",
                  'kg', 1.0, 20000.0),
            Param('max_passes', d.max_passes, 'goals asking for more passes are refused', '',
                  1, 1000),
            Param('goal_timeout', d.goal_timeout, 'sim time to wait for a fresh dump goal', 's',
                  0.1, 600.0),
            Param('goal_fresh', d.goal_fresh, 'a dump goal counts as fresh within this of now',
                  's', 0.01, 10.0),
            Param('goal_settle', d.goal_settle, 'and only when stamped this long after the pass '
                  'began', 's', 0.0, 10.0),
            Param('service_timeout', d.service_timeout, 'sim time for control to answer a '
                  'payload_kg change or the stop', 's', 0.1, 600.0),
            Param('motion_timeout', d.motion_timeout, 'sim time from plan_load to control '
                  'reporting the motion done', 's', 1.0, 600.0),
            Param('dump_dwell', d.dump_dwell, 'sim time after the load motion for the bucket to '
                  'empty over the bed', 's', 0.0, 30.0),
            Param('timing', d.timing, "plan_load's timing of the load and the return: optimal "
                  "(TOPP-RA: the fastest within the limits along the DMP's path) or "
                  "demonstration (the paper's uniform tau)",
                  check=lambda v: None if v in ('optimal', 'demonstration') else
                  f"timing must be 'optimal' or 'demonstration', got {v!r}"),
            Param('return_time_scale', d.return_time_scale, "with the demonstration's timing: "
                  "the return's duration over its demonstration's (the bucket is empty: it may "
                  'swing faster)', '', 0.2, 5.0),
            Param('return_pitch', d.return_pitch, 'bucket pitch q at the end of the return: the '
                  'bucket opened for the next cut', 'rad', 0.0, 6.3),
            Param('control_silence', d.control_silence, 'no control/status (its heartbeat) '
                  'for this long during a motion: control is down, the goal fails', 's', 0.1,
                  60.0),
            Param('feedback_rate', 5.0, 'feedback between the changes of phase, in sim time',
                  'Hz', 0.1, 100.0, read_only=True),
            Param('dig_primitive', d.dig_primitive, 'the whole truck: the dig, from the entry '
                  'to where the load starts'),
            Param('approach_primitive', d.approach_primitive, "the whole truck's first pass: "
                  'to the first entry'),
            Param('map_max_age', d.map_max_age, 'the whole truck: older pile or bed maps are '
                  'not used (sim time)', 's', 0.1, 600.0),
            Param('dig_zone', list(d.dig_zone), 'the whole truck: x, y, radius [m] in base_link '
                  'of the soil to dig (the next cut is chosen there); radius 0: anywhere',
                  check=length_check(3)),
            Param('scout_entries', 3, 'the whole truck: the best this many entries to the next '
                  'cut are each planned as a dig (not executed) and the one predicted to fill '
                  "most is dug; 1: the corridor's best, not planned first", '', 1, 10),
            Param('take_prior', 0.8, 'the whole truck: what a cut takes of its predicted fill '
                  'before any load is weighed (the first cut is fitted to the fill wanted over '
                  'this; then over what the last cuts took); 1: not corrected', '', 0.3, 1.0),
            Param('check_return', True, 'the whole truck: before each load to a dump spot, the '
                  'way back from it (to where the load starts) is planned, not executed; refused '
                  'for the truck, another spot is taken'),
            Param('weigh', True, "the whole truck: the bed's load is the sum of the loads "
                  "weighed from the joints' efforts in each load motion (on-board weighing); "
                  "false: perception/bed_map's mass", read_only=True),
        ])
        self.config = seq.TaskConfig(**{k: p[k] for k in (
            'full_bucket_kg', 'max_passes', 'goal_timeout', 'goal_fresh', 'goal_settle',
            'service_timeout', 'motion_timeout', 'dump_dwell', 'timing', 'return_time_scale',
            'return_pitch', 'control_silence', 'dig_primitive', 'approach_primitive',
            'map_max_age', 'scout_entries', 'take_prior', 'check_return')},
            dig_zone=tuple(p['dig_zone']))
        self.add_post_set_parameters_callback(self._on_params_applied)
        self.run: Optional[seq.LoadSequence] = None   # the goal being executed
        self._handle = None
        self._done: Optional[Future] = None
        self._goal_msg: Optional[LoadGoal] = None
        self._status: Optional[ControlStatus] = None
        self._last_feedback = -1.0

        self.plan_client = self.create_client(PlanLoad, 'dmp_planner/plan_load')
        self.list_client = self.create_client(ListPrimitives, 'dmp_planner/list_primitives')
        self.param_client = self.create_client(SetParameters, 'joint_controller/set_parameters')
        self.stop_client = self.create_client(Trigger, 'control/stop')
        self.create_subscription(LoadGoal, 'truck/load_goal', self._on_load_goal, LATCHED)
        self._maps = {}   # the newest pile and bed maps (whole_truck.MapState)
        self.create_subscription(HeightMap, 'perception/pile_map',
                                 lambda m: self._on_map('pile', m), LATCHED)
        self.create_subscription(HeightMap, 'perception/bed_map',
                                 lambda m: self._on_map('bed', m), LATCHED)
        self.create_subscription(ControlStatus, 'control/status', self._on_status, latched(10))
        self.weigher = None
        if p['weigh']:
            from excavator_control.weighing import PayloadWeigher
            from excavator_description.kinematics import ExcavatorKinematics
            self.weigher = PayloadWeigher(ExcavatorKinematics())
            self.create_subscription(JointState, 'joint_states', self._on_joints, reliable(100))
        self.diag = Diagnostics(self)
        self.status_rate = self.diag.rate('control/status rate', expected_hz=10.0)
        self.refused = self.diag.drops('goals refused', warn=1000000, word='refused')
        # Wakes the executor when a goal ends, so that its coroutine returns at once.
        self._wake = self.create_guard_condition(lambda: None)
        self.feedback_period = 1.0 / p['feedback_rate']
        self.create_timer(0.02, self._tick)  # 50 Hz of sim time: dwell, timeouts, feedback
        self.server = ActionServer(self, LoadTruck, 'excavator/load_truck',
                                   execute_callback=self._execute,
                                   goal_callback=lambda _: GoalResponse.ACCEPT,
                                   cancel_callback=self._on_cancel)
        self.get_logger().info(
            f'load_truck: action excavator/load_truck; full bucket {p["full_bucket_kg"]:g} kg, '
            f'dump dwell {p["dump_dwell"]:g} s, {p["timing"]} timing')

    def _on_params_applied(self, changes) -> None:
        for change in changes:
            if hasattr(self.config, change.name):
                setattr(self.config, change.name, type(getattr(self.config, change.name))(
                    change.value))

    def now(self) -> float:
        return now_s(self.get_clock())

    # --- the action ---------------------------------------------------------------------------
    async def _execute(self, handle) -> LoadTruck.Result:
        goal = handle.request
        passes, why = seq.passes_for(int(goal.passes), float(goal.target_mass_kg), self.config,
                                     dig=bool(goal.dig))
        code = seq.ERROR_INVALID_GOAL
        if why is None and self.run is not None:
            why, code = ('another load_truck goal is running (pass '
                         f'{self.run.feedback.pass_number} of {self.run.feedback.passes_goal});'
                         ' cancel it first, or wait for its result'), seq.ERROR_BUSY
        if why is None and goal.primitive:
            why = await self._primitive_problem(goal.primitive)
        if why is not None or self.run is not None:
            return self._refuse(handle, passes, code, why or 'another goal started meanwhile')
        self.run = seq.LoadSequence(passes, goal.primitive, self.config,
                                    target_kg=float(goal.target_mass_kg) if goal.dig else None,
                                    weigher=self.weigher)
        if self.weigher is not None:
            self.weigher.reset()
        for kind, state in self._maps.items():
            self._feed(self.run.pile_map(state) if kind == 'pile' else self.run.bed_map(state))
        self._handle = handle
        self._done = Future()
        self.get_logger().info(f'goal accepted: {seq.plural(passes)}, primitive '
                               f'{goal.primitive or "by the side"}')
        self._feed(self.run.start(self.now()))
        if self._goal_msg is not None:
            g = self._goal_msg
            self._feed(self.run.load_goal(stamp_s(g.header.stamp), g.side, g.goal, self.now(),
                                          (g.truck_pose.position.x, g.truck_pose.position.y),
                                          _yaw(g.truck_pose.orientation)))
        if self._status is not None:
            self._on_status(self._status, rate=False)
        await self._done
        run, self.run, self._handle = self.run, None, None
        result = self._result(run.result)
        if run.result.success:
            handle.succeed()
        elif handle.is_cancel_requested:
            handle.canceled()
        else:
            handle.abort()
        if run.result.success:  # one call site per severity (rclpy wants that)
            self.get_logger().info(f'goal ended: {run.result.message}')
        else:
            self.get_logger().warning(f'goal ended: {run.result.message}')
        return result

    async def _primitive_problem(self, primitive: str) -> Optional[str]:
        # Discovery of a planner that just started may still be on its way: wait for it (wall
        # time, once per goal) rather than refuse a goal for how fast the graph came up.
        if not self.list_client.wait_for_service(timeout_sec=DISCOVERY_WAIT):
            return ('the planner is not available (dmp_planner/list_primitives): cannot check '
                    f'the primitive {primitive!r}')
        answer = await self.list_client.call_async(ListPrimitives.Request())
        return seq.primitive_problem(primitive, list(answer.names))

    def _refuse(self, handle, passes: int, code: int, why: str) -> LoadTruck.Result:
        self.refused.add(why)
        self.get_logger().warning(f'goal refused: {why}')
        r = seq.Result(False, code, f'goal refused, nothing moved: {why}', passes_goal=passes)
        handle.abort()
        return self._result(r)

    def _on_cancel(self, handle) -> CancelResponse:
        if self.run is not None and handle is self._handle:
            self.get_logger().info('cancel requested: stopping the arm')
            self._feed(self.run.cancel(self.now()))
        return CancelResponse.ACCEPT

    # --- the sequence's inputs -------------------------------------------------------------------
    def _tick(self) -> None:
        if self.run is None:
            return
        now = self.now()
        self._feed(self.run.tick(now))
        if self.run is not None and now - self._last_feedback >= self.feedback_period:
            self._publish_feedback(now, self.run.feedback)

    def _on_load_goal(self, msg: LoadGoal) -> None:
        self._goal_msg = msg
        if self.run is not None:
            self._feed(self.run.load_goal(stamp_s(msg.header.stamp), msg.side, msg.goal,
                                          self.now(), (msg.truck_pose.position.x,
                                                       msg.truck_pose.position.y),
                                          _yaw(msg.truck_pose.orientation)))

    def _on_map(self, kind: str, msg: HeightMap) -> None:
        n = int(msg.width) * int(msg.height)
        if n == 0 or len(msg.heights) != n:
            self.get_logger().warning(f'perception/{kind}_map whose heights do not fill width x '
                                      'height; ignored', throttle_duration_sec=10.0)
            return
        state = MapState(stamp_s(msg.header.stamp), msg.header.frame_id, msg.origin_x,
                         msg.origin_y, msg.resolution,
                         np.asarray(msg.heights, dtype=float).reshape(msg.height, msg.width),
                         msg.mass_kg, msg.centre_offset_m, msg.seen_share)
        self._maps[kind] = state
        if self.run is not None:
            self._feed(self.run.pile_map(state) if kind == 'pile' else self.run.bed_map(state))

    def _on_joints(self, msg: JointState) -> None:
        if self.run is None:
            return
        names = list(msg.name)
        if not all(n in names for n in JOINT_NAMES) or \
                not len(msg.position) == len(msg.velocity) == len(msg.effort) == len(names):
            self.get_logger().warning('joint_states without the position, velocity and effort '
                                      f'of each of {", ".join(JOINT_NAMES)}: not weighed',
                                      throttle_duration_sec=10.0)
            return
        i = [names.index(n) for n in JOINT_NAMES]
        self.run.joint_state(stamp_s(msg.header.stamp), [msg.position[k] for k in i],
                             [msg.velocity[k] for k in i], [msg.effort[k] for k in i])

    def _on_status(self, msg: ControlStatus, rate: bool = True) -> None:
        self._status = msg
        if rate:
            self.status_rate.tick(stamp_s(msg.header.stamp))
        if self.run is None:
            return
        state = CONTROL_STATES.get(msg.code, f'unknown ({msg.code})')
        self._feed(self.run.control(state, stamp_s(msg.trajectory_stamp), msg.message,
                                    msg.tracking_error, msg.progress, msg.tracking_rms,
                                    msg.tracking_max, self.now(), stamp_s(msg.header.stamp)))

    # --- the sequence's requests ---------------------------------------------------------------
    def _feed(self, requests: List[Any]) -> None:
        """Carry out the sequence's requests; publish its feedback; end the goal when it is."""
        run = self.run
        if run is None:
            return
        for request in requests:
            if isinstance(request, seq.SetPayload):
                self._set_payload(run, request.kg)
            elif isinstance(request, seq.Plan):
                self._plan(run, request)
            elif isinstance(request, seq.Stop):
                self._stop(run)
        if run is not self.run:
            return
        while run.emitted:
            self._publish_feedback(self.now(), run.emitted.pop(0))
        if run.finished and self._done is not None and not self._done.done():
            self._done.set_result(True)
            self._wake.trigger()

    def _call(self, client, request, name: str, run, answer) -> None:
        """Call a service; hand its answer (or why there is none) to answer(response, why)."""
        if not client.service_is_ready():
            answer(None, f'the service {name} is not available')
            return

        def done(future) -> None:
            if run is not self.run:
                return  # the goal ended meanwhile
            try:
                answer(future.result(), '')
            except Exception as exc:  # noqa: BLE001 - said to the sequence
                answer(None, f'{name} failed: {exc!r}')
        client.call_async(request).add_done_callback(done)

    def _set_payload(self, run, kg: float) -> None:
        req = SetParameters.Request(parameters=[Parameter(
            name='payload_kg', value=ParameterValue(type=ParameterType.PARAMETER_DOUBLE,
                                                    double_value=float(kg)))])

        def answer(res, why: str) -> None:
            ok = res is not None and bool(res.results) and res.results[0].successful
            if res is not None and not ok:
                why = res.results[0].reason if res.results else 'no answer'
            self._feed(run.payload_set(ok, why, self.now()))
        self._call(self.param_client, req, 'joint_controller/set_parameters', run, answer)

    def _plan(self, run, plan: seq.Plan) -> None:
        req = PlanLoad.Request(primitive=plan.primitive, use_goal=plan.use_goal,
                               goal=[float(v) for v in plan.goal], execute=plan.execute,
                               use_start=plan.use_start,
                               start=[float(v) for v in plan.start],
                               timing=(PlanLoad.Request.TIMING_OPTIMAL
                                       if plan.timing == 'optimal'
                                       else PlanLoad.Request.TIMING_DEMONSTRATION),
                               time_scale=float(plan.time_scale),
                               bucket_empty=plan.bucket_empty, fill_kg=float(plan.fill_kg))

        def answer(res, why: str) -> None:
            if res is None:
                self._feed(run.planned(False, why, '', [], None, [], 0.0, self.now()))
                return
            traj = res.trajectory
            n = len(traj.time_from_start)
            dims = max(len(traj.dims), 1)
            start = list(traj.positions[:dims]) if n else []
            duration = float(traj.time_from_start[-1]) if n else 0.0
            self._feed(run.planned(res.success, res.message, res.primitive, res.goal,
                                   stamp_s(traj.header.stamp), start, duration, self.now(),
                                   float(res.duration_bound), float(res.predicted_fill_kg)))
        self._call(self.plan_client, req, 'dmp_planner/plan_load', run, answer)

    def _stop(self, run) -> None:
        def answer(res, why: str) -> None:
            self._feed(run.stopped(res is not None and res.success,
                                   res.message if res is not None else why, self.now()))
        self._call(self.stop_client, Trigger.Request(), 'control/stop', run, answer)

    def _publish_feedback(self, now: float, fb: seq.Feedback) -> None:
        if self._handle is None:
            return
        self._last_feedback = now
        self._handle.publish_feedback(LoadTruck.Feedback(
            phase=fb.phase, phase_name=fb.phase_name, text=fb.text, pass_number=fb.pass_number,
            passes_goal=fb.passes_goal, bed_mass_kg=float(fb.bed_mass_kg),
            tracking_error=float(fb.tracking_error), pitch_error=float(fb.pitch_error),
            progress=float(min(max(fb.progress, 0.0), 1.0))))

    @staticmethod
    def _result(r: seq.Result) -> LoadTruck.Result:
        def num(v: float) -> float:
            return float(v) if np.isfinite(v) else float('nan')
        return LoadTruck.Result(
            success=r.success, error_code=r.error_code, message=r.message,
            passes_goal=r.passes_goal, passes=r.passes, primitive=r.primitive,
            goal=[num(v) for v in (list(r.goal) + [float('nan')] * 4)[:4]],
            bed_mass_kg=float(r.bed_mass_kg), cycle_times=[float(v) for v in r.cycle_times],
            cycle_bounds=[float(v) for v in r.cycle_bounds],
            load_times=[float(v) for v in r.load_times], tracking_rms=num(r.tracking_rms),
            tracking_max=num(r.tracking_max), final_error=num(r.final_error),
            dig_times=[float(v) for v in r.dig_times],
            dig_fills_kg=[float(v) for v in r.dig_fills],
            dig_predicted_kg=[num(v) for v in r.dig_predicted],
            bed_masses_kg=[num(v) for v in r.bed_masses],
            weighed_kg=[float(v) for v in r.weighed])


def _yaw(o) -> float:
    return math.atan2(2.0 * (o.w * o.z + o.x * o.y), 1.0 - 2.0 * (o.y * o.y + o.z * o.z))


def main(args=None) -> None:
    spin(lambda: [LoadTruckNode()], args=args, name='load_truck')


if __name__ == '__main__':
    main()
