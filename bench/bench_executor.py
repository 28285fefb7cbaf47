#!/usr/bin/env python3
"""rclpy's executors: the CPU that each delivered message costs a node, against the peers.

    python bench/bench_executor.py [--messages N] [--rate HZ] [--domain D]

A publisher process sends /clock and /joint_states in pairs, as the simulator does each 10 ms
of sim time (here HZ pairs a second of wall time, N messages in all). A subscriber process
takes them on one executor and reports its CPU time (user + system, every thread, the idle
rate measured before the messages subtracted) over the messages it took. Subscribers:
- bare: a node without parameter services, two subscriptions, nothing else;
- like ours: a node as the project's nodes are (use_sim_time, so rclpy's TimeSource takes
  /clock; its parameter services; a joint_states subscription; 12 more subscriptions, 4
  services and 4 clients that stay idle; a 50 Hz timer);
each on rclpy's SingleThreadedExecutor (every node's executor, excavator_common.spin), its
MultiThreadedExecutor and rclpy.experimental's EventsExecutor. Then how each executor fires a
sim-time timer (every node here times in sim time): a 0.05 s timer while /clock runs 2 s of
sim time at 100 Hz, 5x faster than real time: the ticks it fired and the distinct periods
(0.05 s of sim time) they fell in; 40 and 40 is right, more ticks than periods is a timer
fired again in a period. Each subscriber is a process of its own, run one after the other.
Prints a markdown table.
"""
import argparse
import json
import os
import resource
import subprocess
import sys
import time

HERE = os.path.abspath(__file__)
EXECUTORS = ['single', 'multi', 'events']


def _executor(kind: str):
    from rclpy.executors import MultiThreadedExecutor, SingleThreadedExecutor
    if kind == 'events':
        from rclpy.experimental.events_executor import EventsExecutor
        return EventsExecutor()
    return MultiThreadedExecutor(num_threads=2) if kind == 'multi' else SingleThreadedExecutor()


def _cpu() -> float:
    r = resource.getrusage(resource.RUSAGE_SELF)
    return r.ru_utime + r.ru_stime


def role_pub(ns) -> None:
    import rclpy
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    rclpy.init()
    node = rclpy.create_node('bench_executor_pub')
    clock = node.create_publisher(Clock, '/clock', 10)
    joints = node.create_publisher(JointState, '/joint_states', 10)
    deadline = time.monotonic() + 10.0
    while (clock.get_subscription_count() == 0 and joints.get_subscription_count() == 0
           and time.monotonic() < deadline):
        time.sleep(0.05)
    time.sleep(0.5)
    period = 1.0 / ns.rate
    start = time.monotonic()
    for i in range(ns.messages // 2):
        t = i * 0.01   # 10 ms of sim time a pair, as the simulator's 100 Hz
        stamp = Time(sec=int(t), nanosec=int(round((t % 1.0) * 1e9)) % 1000000000)
        clock.publish(Clock(clock=stamp))
        msg = JointState(name=['swing', 'boom', 'stick', 'bucket'], position=[0.1] * 4,
                         velocity=[0.0] * 4, effort=[0.0] * 4)
        msg.header.stamp = stamp
        joints.publish(msg)
        ahead = start + (i + 1) * period - time.monotonic()
        if ahead > 0.0:
            time.sleep(ahead)
    time.sleep(1.0)
    node.destroy_node()
    rclpy.try_shutdown()


def role_sub(ns) -> None:
    import rclpy
    from rclpy.clock import Clock as RosClock, ClockType
    from rclpy.parameter import Parameter
    from rosgraph_msgs.msg import Clock
    from sensor_msgs.msg import JointState
    from std_msgs.msg import Float64
    from std_srvs.srv import Trigger
    rclpy.init()
    like_ours = ns.node == 'ours'
    node = rclpy.create_node(
        'bench_executor_sub', start_parameter_services=like_ours,
        parameter_overrides=[Parameter('use_sim_time', Parameter.Type.BOOL, like_ours)])
    count = [0]
    first = [None]

    def on_msg(_msg) -> None:
        if first[0] is None:
            first[0] = (_cpu(), time.monotonic())
        count[0] += 2 if like_ours else 1   # like ours: the TimeSource took the pair's clock

    node.create_subscription(JointState, '/joint_states', on_msg, 10)
    if like_ours:
        for k in range(12):
            node.create_subscription(Float64, f'/bench_idle_{k}', lambda _m: None, 10)
        for k in range(4):
            node.create_service(Trigger, f'/bench_srv_{k}', lambda _r, s: s)
            node.create_client(Trigger, f'/bench_cli_{k}')
        node.create_timer(0.02, lambda: None, clock=RosClock(clock_type=ClockType.STEADY_TIME))
    else:
        node.create_subscription(Clock, '/clock', on_msg, 10)
    executor = _executor(ns.executor)
    executor.add_node(node)
    # The idle rate (DDS's own threads, the timer) before any message
    idle_start, wall_start = _cpu(), time.monotonic()
    while time.monotonic() - wall_start < 1.0:
        executor.spin_once(timeout_sec=0.05)
    idle_rate = (_cpu() - idle_start) / (time.monotonic() - wall_start)
    print('ready', flush=True)
    deadline = time.monotonic() + 60.0
    while count[0] < ns.messages and time.monotonic() < deadline:
        if first[0] is not None and time.monotonic() - first[0][1] > \
                2.0 * ns.messages / ns.rate / 2 + 5.0:
            break   # the rest were lost
        executor.spin_once(timeout_sec=0.1)
    cpu1, wall1 = _cpu(), time.monotonic()
    cpu0, wall0 = first[0] if first[0] is not None else (cpu1, wall1)
    used = max(0.0, (cpu1 - cpu0) - idle_rate * (wall1 - wall0))
    print(json.dumps({'messages': count[0], 'cpu_s': used, 'idle_rate': idle_rate,
                      'us_per_msg': 1e6 * used / max(1, count[0])}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def role_simtimer(ns) -> None:
    import rclpy
    from rclpy.parameter import Parameter
    rclpy.init()
    node = rclpy.create_node('bench_executor_timer', parameter_overrides=[
        Parameter('use_sim_time', Parameter.Type.BOOL, True)])
    ticks = []
    node.create_timer(0.05, lambda: ticks.append(node.get_clock().now().nanoseconds))
    executor = _executor(ns.executor)
    executor.add_node(node)
    print('ready', flush=True)
    end = time.monotonic() + ns.listen
    while time.monotonic() < end:
        executor.spin_once(timeout_sec=0.05)
    periods = {round(t * 1e-9 / 0.05) for t in ticks}
    print(json.dumps({'ticks': len(ticks), 'periods': len(periods)}), flush=True)
    executor.shutdown()
    node.destroy_node()
    rclpy.try_shutdown()


def role_clock(ns) -> None:
    import rclpy
    from builtin_interfaces.msg import Time
    from rosgraph_msgs.msg import Clock
    rclpy.init()
    node = rclpy.create_node('bench_executor_clock')
    pub = node.create_publisher(Clock, '/clock', 10)
    deadline = time.monotonic() + 10.0
    while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
        time.sleep(0.05)
    time.sleep(0.5)
    for i in range(201):   # 2 s of sim time at 100 Hz, 5x faster than real time
        t = i * 0.01
        pub.publish(Clock(clock=Time(sec=int(t), nanosec=int(round((t % 1.0) * 1e9))
                                     % 1000000000)))
        time.sleep(0.002)
    node.destroy_node()
    rclpy.try_shutdown()


def _child(role: str, ns, *extra: str) -> subprocess.Popen:
    args = [sys.executable, HERE, '--role', role, '--messages', str(ns.messages),
            '--rate', str(ns.rate), *extra]
    return subprocess.Popen(args, stdout=subprocess.PIPE, text=True,
                            stderr=subprocess.DEVNULL)


def _wait_ready(proc: subprocess.Popen) -> bool:
    """Whether the child printed 'ready' (it prints nothing else first; EOF if it died)."""
    return proc.stdout.readline().strip() == 'ready'


def _result(proc: subprocess.Popen, timeout: float):
    try:
        out, _ = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        return None
    for line in out.splitlines():
        if line.startswith('{'):
            return json.loads(line)
    return None


def run_messages(ns, node: str, executor: str):
    sub = _child('sub', ns, '--node', node, '--executor', executor)
    if not _wait_ready(sub):
        sub.kill()
        return None
    pub = _child('pub', ns)
    res = _result(sub, 2.0 * ns.messages / ns.rate + 40.0)
    pub.kill()
    pub.communicate()
    return res


def run_simtimer(ns, executor: str):
    listen = 6.0
    timer = _child('simtimer', ns, '--executor', executor, '--listen', str(listen))
    if not _wait_ready(timer):
        timer.kill()
        return None
    clock = _child('clock', ns)
    res = _result(timer, listen + 20.0)
    clock.kill()
    clock.communicate()
    return res


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--messages', type=int, default=4000)
    ap.add_argument('--rate', type=float, default=200.0, help='pairs a second of wall time')
    ap.add_argument('--domain', type=int, default=None,
                    help='ROS domain (default ROS_DOMAIN_ID, else 77)')
    ap.add_argument('--role', default='main', help=argparse.SUPPRESS)
    ap.add_argument('--node', default='bare', help=argparse.SUPPRESS)
    ap.add_argument('--executor', default='single', help=argparse.SUPPRESS)
    ap.add_argument('--listen', type=float, default=6.0, help=argparse.SUPPRESS)
    ns = ap.parse_args()
    if ns.role != 'main':
        {'pub': role_pub, 'sub': role_sub, 'simtimer': role_simtimer,
         'clock': role_clock}[ns.role](ns)
        return
    os.environ['ROS_DOMAIN_ID'] = str(ns.domain if ns.domain is not None
                                      else os.environ.get('ROS_DOMAIN_ID', '77'))
    load = os.getloadavg()[0]
    print(f'{ns.messages} messages (/clock and /joint_states pairs at {ns.rate:.0f} pairs/s), '
          f'ROS_DOMAIN_ID {os.environ["ROS_DOMAIN_ID"]}, {os.cpu_count()} cores, load average '
          f'{load:.1f} at the start\n')
    print('| executor | node | messages taken | CPU a message [us] | sim-time timer: ticks '
          '(periods) of 40 |')
    print('|---|---|---:|---:|---|')
    for executor in EXECUTORS:
        res = run_simtimer(ns, executor)
        ticks = 'no answer' if res is None else f'{res["ticks"]} ({res["periods"]})'
        for node in ('bare', 'ours'):
            res = run_messages(ns, node, executor)
            took = '-' if res is None else str(res['messages'])
            us = '-' if res is None else f'{res["us_per_msg"]:.0f}'
            print(f'| {executor} | {"bare" if node == "bare" else "like ours"} | {took} | '
                  f'{us} | {ticks} |', flush=True)


if __name__ == '__main__':
    main()
