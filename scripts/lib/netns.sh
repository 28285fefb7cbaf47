# Sourced by netns_demo.sh (after env.sh): three "hosts" as Linux network namespaces joined by a
# bridge in the root namespace, on a private test subnet; their links, counters and cleanup.
# Needs root (ip netns, veth, bridge). Nothing here touches the root namespace's own addresses
# or routes: the bridge has no address, so no traffic leaves the namespaces made here.
#
#   NETNS_PREFIX (default exc; 1 to 7 of [a-z0-9]) names everything: the namespaces
#   <prefix>-sim, <prefix>-robot, <prefix>-station, the bridge <prefix>-br and the bridge-side
#   veths <prefix>-<host>. Inside each namespace the host's end is eth0.
#   NETNS_SUBNET (default 10.77.0): /24; the hosts are .11 (sim), .12 (robot), .13 (station).
#
#   netns_check               exit status 0 if this machine lets us make a namespace (it tries)
#   netns_up [--no-multicast] remove leftovers of the same names, then make the hosts
#                             --no-multicast: the bridge forwards no multicast between hosts
#                             (inside a host, multicast loops back as on a real one)
#   netns_down                end what still runs in the namespaces, remove them and the links
#   netns_name HOST / netns_addr HOST / netns_peers HOST   names, addresses, ROS_STATIC_PEERS
#   netns_exec HOST CMD ...   CMD in HOST's namespace, with the environment of this shell; with
#                             NETNS_STATIC_PEERS=1, ROS_STATIC_PEERS set to the other hosts
#   netns_argv HOST           the same as an array, NETNS_ARGV, to put before a command (for
#                             procs_start, which runs commands, not functions)
#   netns_link HOST up|down   the host's eth0 (a cut of its link)
#   netns_counters            one line: wall time [s], then per host the bytes the host sent
#                             and received (read on the bridge side of its veth)
#   netns_write_tools DIR     write the Python helpers of a run into DIR: watch.py (the
#                             station's /clock listener and the cut), reset.py (/mujoco_sim/reset
#                             for the next load), report.py (the link report, the cut, the
#                             verdict). They are text here because this work adds no package
#                             files; they would fit excavator_bringup as console scripts.
NETNS_PREFIX="${NETNS_PREFIX:-exc}"
NETNS_SUBNET="${NETNS_SUBNET:-10.77.0}"
NETNS_HOSTS=(sim robot station)
NETNS_STATIC_PEERS="${NETNS_STATIC_PEERS:-0}"

_netns_fail() { echo "netns.sh: $*" >&2; return 1; }

netns_name() { echo "${NETNS_PREFIX}-$1"; }

netns_addr() {
  case "$1" in
    sim) echo "${NETNS_SUBNET}.11" ;;
    robot) echo "${NETNS_SUBNET}.12" ;;
    station) echo "${NETNS_SUBNET}.13" ;;
    *) _netns_fail "unknown host '$1'" ;;
  esac
}

netns_peers() {
  local h peers=()
  for h in "${NETNS_HOSTS[@]}"; do [ "$h" = "$1" ] || peers+=("$(netns_addr "$h")"); done
  (IFS=';'; echo "${peers[*]}")
}

_netns_valid() {
  [[ "$NETNS_PREFIX" =~ ^[a-z0-9]{1,7}$ ]] \
    || _netns_fail "NETNS_PREFIX '$NETNS_PREFIX' must be 1 to 7 of [a-z0-9]"
  [[ "$NETNS_SUBNET" =~ ^[0-9]+\.[0-9]+\.[0-9]+$ ]] \
    || _netns_fail "NETNS_SUBNET '$NETNS_SUBNET' must be three octets, e.g. 10.77.0"
}

netns_check() {
  local probe="${NETNS_PREFIX}-probe$$"
  ip netns add "$probe" 2>/dev/null || return 1
  ip netns exec "$probe" ip link set lo up 2>/dev/null; local rc=$?
  ip netns del "$probe" 2>/dev/null
  return "$rc"
}

netns_down() {
  local h ns pids
  _netns_valid || return 1
  for h in "${NETNS_HOSTS[@]}"; do
    ns="$(netns_name "$h")"
    [ -e "/run/netns/$ns" ] || continue  # where `ip netns add` keeps its handle
    # What still runs there was started by a run of this script (names are its own): TERM,
    # then KILL after 5 s, each by its pid.
    pids="$(ip netns pids "$ns" 2>/dev/null || true)"
    if [ -n "$pids" ]; then
      echo "[netns] ending what still runs in $ns: $(echo $pids)" >&2
      # shellcheck disable=SC2086
      kill -TERM $pids 2>/dev/null || true
      for _ in $(seq 50); do
        pids="$(ip netns pids "$ns" 2>/dev/null || true)"; [ -z "$pids" ] && break; sleep 0.1
      done
      # shellcheck disable=SC2086
      [ -n "$pids" ] && kill -KILL $pids 2>/dev/null || true
    fi
    ip netns del "$ns" 2>/dev/null || true
  done
  for h in "${NETNS_HOSTS[@]}"; do
    ip link del "${NETNS_PREFIX}-$h" 2>/dev/null || true  # its peer goes with it
  done
  ip link del "${NETNS_PREFIX}-br" 2>/dev/null || true
}

netns_up() {
  local multicast=1 h ns dev
  [ "${1:-}" = "--no-multicast" ] && multicast=0
  _netns_valid || return 1
  netns_down
  ip link add "${NETNS_PREFIX}-br" type bridge
  # No snooping: multicast is flooded to every port that allows it (mcast_flood), so discovery
  # does not depend on IGMP timing; --no-multicast switches the flooding off on every port.
  ip link set "${NETNS_PREFIX}-br" type bridge mcast_snooping 0
  ip link set "${NETNS_PREFIX}-br" up
  for h in "${NETNS_HOSTS[@]}"; do
    ns="$(netns_name "$h")"; dev="${NETNS_PREFIX}-$h"
    ip netns add "$ns"
    ip link add "$dev" type veth peer name eth0 netns "$ns"
    ip link set "$dev" master "${NETNS_PREFIX}-br"
    [ "$multicast" = 1 ] || bridge link set dev "$dev" mcast_flood off
    ip link set "$dev" up
    ip -n "$ns" link set lo up
    ip -n "$ns" addr add "$(netns_addr "$h")/24" dev eth0
    ip -n "$ns" link set eth0 up
    # DDS discovery sends to 239.255.0.1: without a default route it needs this one.
    ip -n "$ns" route add 224.0.0.0/4 dev eth0
  done
  # The links are up once each eth0 has its carrier (veth: at once, but say so if not).
  for h in "${NETNS_HOSTS[@]}"; do
    for _ in $(seq 50); do
      ip -n "$(netns_name "$h")" link show eth0 | grep -q 'LOWER_UP' && break; sleep 0.1
    done
  done
}

netns_argv() {
  NETNS_ARGV=(ip netns exec "$(netns_name "$1")" env)
  if [ "$NETNS_STATIC_PEERS" = 1 ]; then
    NETNS_ARGV+=(ROS_STATIC_PEERS="$(netns_peers "$1")")
  else
    NETNS_ARGV+=(-u ROS_STATIC_PEERS)
  fi
}

netns_exec() {
  netns_argv "$1"; shift
  "${NETNS_ARGV[@]}" "$@"
}

netns_link() { ip -n "$(netns_name "$1")" link set eth0 "$2"; }

netns_counters() {
  local h dev line
  line="$(date +%s.%N)"
  for h in "${NETNS_HOSTS[@]}"; do
    dev="/sys/class/net/${NETNS_PREFIX}-$h/statistics"
    # The bridge side of the veth receives what the host sends, and sends what it receives.
    line="$line $(cat "$dev/rx_bytes" 2>/dev/null || echo nan) $(cat "$dev/tx_bytes" 2>/dev/null || echo nan)"
  done
  echo "$line"
}

netns_write_tools() {
  local dir="$1"
  mkdir -p "$dir"
  cat > "$dir/watch.py" <<'PY'
"""The station's listener: sim time, control's states, the arm and the truck; the link cut.

    watch.py --timeline CSV --events JSON [--cut S --cut-at T --robot-ns NS]

It never uses sim time for its own clock: it reads /clock, so that it sees sim time stand still
or jump. The cut: T [s of sim time] after control's first `executing` status (the load motion's
start), eth0 of the robot's namespace goes down for S [s of wall time: an outage lasts as long
as it lasts, whatever the simulator does meanwhile], then up again. Rows of the timeline every
0.05 s of sim time; the events (the cut, every change of control's state) when it ends.
"""
import argparse
import json
import math
import subprocess
import sys
import threading
import time

from excavator_common.spin import spin
from excavator_common.timeutil import stamp_s
from excavator_interfaces.msg import Clearance, ControlStatus
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, QoSProfile, ReliabilityPolicy
from rosgraph_msgs.msg import Clock
from sensor_msgs.msg import JointState

JOINTS = ('swing_joint', 'boom_joint', 'stick_joint', 'bucket_joint')
BEST_EFFORT = QoSProfile(depth=10, reliability=ReliabilityPolicy.BEST_EFFORT)
LATCHED = QoSProfile(depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)


class Watcher(Node):

    def __init__(self, ns):
        super().__init__('netns_watch')
        self.ns = ns
        self.lock = threading.Lock()
        self.sim = math.nan
        self.clearance = None
        self.state = ''
        self.link_up = True
        self.motion_start = None
        self.cut = {}
        self.statuses = []
        self.last_row = -math.inf
        self.contacts_max = 0
        self.timeline = open(ns.timeline, 'w')
        self.timeline.write('wall,sim,link_up,state,q_swing,q_boom,q_stick,q_bucket,qd_swing,'
                            'qd_boom,qd_stick,qd_bucket,bucket_truck,arm_truck,contacts\n')
        self.create_subscription(Clock, '/clock', self.on_clock, BEST_EFFORT)
        self.create_subscription(ControlStatus, '/control/status', self.on_status, LATCHED)
        self.create_subscription(JointState, '/joint_states', self.on_joints, BEST_EFFORT)
        self.create_subscription(Clearance, '/sim/clearance', self.on_clearance, BEST_EFFORT)

    def on_clock(self, msg):
        now = stamp_s(msg.clock)
        with self.lock:
            if now < self.sim - 0.5 and not self.cut:
                self.motion_start = None  # a reset before the cut: wait for the next motion
            self.sim = now
            due = (self.ns.cut > 0 and not self.cut and self.motion_start is not None
                   and now >= self.motion_start + self.ns.cut_at)
        if due:
            self.cut_link(now)

    def cut_link(self, now):
        subprocess.run(['ip', '-n', self.ns.robot_ns, 'link', 'set', 'eth0', 'down'], check=True)
        with self.lock:
            self.link_up = False
            self.cut = {'down_wall': time.time(), 'down_sim': now, 'duration_wall': self.ns.cut,
                        'at_after_motion_start': self.ns.cut_at}
        print(f'[cut] robot link down at sim {now:.3f} s ({self.ns.cut_at:g} s into the load '
              f'motion) for {self.ns.cut:g} s of wall time', flush=True)
        threading.Thread(target=self.restore, daemon=True).start()

    def restore(self):
        time.sleep(self.ns.cut)
        self.link_back()

    def link_back(self):
        """The robot's link up again (once; also at exit, so that no run leaves it cut)."""
        with self.lock:
            if self.link_up or not self.cut:
                return
            self.link_up = True
        subprocess.run(['ip', '-n', self.ns.robot_ns, 'link', 'set', 'eth0', 'up'], check=False)
        with self.lock:
            self.cut.update(up_wall=time.time(), up_sim=self.sim)
            c = dict(self.cut)
        print(f'[cut] robot link up at sim {c["up_sim"]:.3f} s after '
              f'{c["up_wall"] - c["down_wall"]:.2f} s of wall time; sim time went on '
              f'{c["up_sim"] - c["down_sim"]:.3f} s meanwhile (as heard at the station)',
              flush=True)

    def on_status(self, msg):
        with self.lock:
            if msg.code == ControlStatus.EXECUTING and self.motion_start is None:
                self.motion_start = stamp_s(msg.header.stamp)
            if msg.state != self.state:
                self.state = msg.state
                self.statuses.append({'state': msg.state, 'stamp': stamp_s(msg.header.stamp),
                                      'wall': time.time(), 'sim_heard': self.sim,
                                      'message': msg.message[:300]})

    def on_clearance(self, msg):
        with self.lock:
            self.clearance = msg
            self.contacts_max = max(self.contacts_max, msg.machine_truck_contacts)

    def on_joints(self, msg):
        t = stamp_s(msg.header.stamp)
        with self.lock:
            if t - self.last_row < 0.05 and t >= self.last_row:
                return
            self.last_row = t
            try:
                idx = [list(msg.name).index(j) for j in JOINTS]
            except ValueError:
                return
            qd = [msg.velocity[i] if len(msg.velocity) > i else math.nan for i in idx]
            c = self.clearance
            row = [f'{time.time():.3f}', f'{t:.3f}', str(int(self.link_up)), self.state]
            row += [f'{msg.position[i]:.5f}' for i in idx] + [f'{v:.4f}' for v in qd]
            row += [f'{c.bucket_truck:.4f}', f'{c.arm_truck:.4f}',
                    str(c.machine_truck_contacts)] if c is not None else ['nan', 'nan', '0']
        self.timeline.write(','.join(row) + '\n')

    def stop(self):
        self.link_back()  # never leave the robot cut off
        self.timeline.close()
        with self.lock:
            out = {'motion_start_sim': self.motion_start, 'cut': self.cut,
                   'statuses': self.statuses, 'contacts_max': self.contacts_max,
                   'last_sim': self.sim}
        with open(self.ns.events, 'w') as f:
            json.dump(out, f, indent=1)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--timeline', required=True)
    ap.add_argument('--events', required=True)
    ap.add_argument('--cut', type=float, default=0.0, help='[s] wall time of the outage')
    ap.add_argument('--cut-at', type=float, default=2.0,
                    help='[s] sim time after the load motion starts')
    ap.add_argument('--robot-ns', default='')
    ns, rest = ap.parse_known_args()
    spin(lambda: [Watcher(ns)], args=[sys.argv[0]] + rest, name='netns_watch')


if __name__ == '__main__':
    main()
PY
  cat > "$dir/reset.py" <<'PY'
"""Reset the simulator (/mujoco_sim/reset: a full bucket, the arm at its start, the truck back)
for the next load, and wait until /clock shows the new time base."""
import sys
import time

from excavator_common.spin import background_node
from excavator_common.timeutil import stamp_s
from rosgraph_msgs.msg import Clock
from std_srvs.srv import Trigger


def main():
    clock = []
    with background_node('netns_reset') as node:
        node.create_subscription(Clock, '/clock', lambda m: clock.append(stamp_s(m.clock)), 10)
        client = node.create_client(Trigger, '/mujoco_sim/reset')
        deadline = time.monotonic() + 30.0
        while not clock and time.monotonic() < deadline:
            time.sleep(0.05)
        before = clock[-1] if clock else 0.0
        if not client.wait_for_service(timeout_sec=30.0):
            print('reset: /mujoco_sim/reset is not available', file=sys.stderr)
            return 1
        res = client.call(Trigger.Request(), timeout_sec=30.0)
        if res is None or not res.success:
            print(f'reset: refused: {getattr(res, "message", "no answer")}', file=sys.stderr)
            return 1
        while time.monotonic() < deadline and not (clock and clock[-1] < before):
            time.sleep(0.05)
        print(f'[reset] {res.message} (sim time {before:.2f} s -> {clock[-1]:.2f} s)',
              flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
PY
  cat > "$dir/report.py" <<'PY'
"""The run's report: bytes per second over each host's veth, the cut, each load's verdict.

    report.py --counters TXT --timeline CSV --spans JSON --events JSON --out DIR --loads N

counters: rows of `wall sent received ...` per host (netns_counters); the timeline maps wall
time to sim time (watch.py's rows, sim time as the station hears it); spans: name -> [wall
start, wall end]. Writes link.json, link.txt, netns_summary.json and netns_summary.txt into
DIR and prints the two texts. Exit status 0 when every load kept 0 contacts with the truck and
the last load succeeded.
"""
import argparse
import bisect
import json
import math
from pathlib import Path
import sys

HOSTS = ('sim', 'robot', 'station')
REST = 0.05  # [rad/s] every joint slower than this: stopped (the brakes' hold jitters below)
HELD = 0.02  # [rad] a stopped arm moved no joint more than this: held (about 0.15 m at reach)
JOINTS = ('swing', 'boom', 'stick', 'bucket')


def load_counters(path):
    rows = []
    for line in Path(path).read_text().split('\n'):
        parts = line.split()
        if len(parts) == 1 + 2 * len(HOSTS):
            try:
                rows.append([float(v) for v in parts])
            except ValueError:
                pass
    return rows


def load_timeline(path):
    rows = []
    if not Path(path).is_file():
        return rows
    lines = Path(path).read_text().split('\n')
    keys = lines[0].split(',')
    for line in lines[1:]:
        parts = line.split(',')
        if len(parts) != len(keys):
            continue
        row = dict(zip(keys, parts))
        try:
            for k in keys:
                if k != 'state':
                    row[k] = float(row[k])
        except ValueError:
            continue
        rows.append(row)
    return rows


def at(rows, wall):
    """Counters at wall time, linear between the samples around it."""
    walls = [r[0] for r in rows]
    i = bisect.bisect_left(walls, wall)
    if i <= 0:
        return rows[0][1:]
    if i >= len(rows):
        return rows[-1][1:]
    a, b = rows[i - 1], rows[i]
    w = (wall - a[0]) / (b[0] - a[0]) if b[0] > a[0] else 0.0
    return [x + w * (y - x) for x, y in zip(a[1:], b[1:])]


def sim_span(timeline, w0, w1):
    """Sim time heard at the station between two wall times: the sum of its steps forward (a
    reset, where sim time goes back to 0, adds nothing), and the first and last sim times."""
    rows = [r['sim'] for r in timeline if r['wall'] <= w0][-1:]  # sim time at w0
    rows += [r['sim'] for r in timeline if w0 < r['wall'] <= w1]
    if not rows:
        return math.nan, math.nan, math.nan
    steps = sum(b - a for a, b in zip(rows, rows[1:]) if b > a)
    return steps, rows[0], rows[-1]


def mb(v):
    return f'{v / 1e6:8.3f}'


def link_report(rows, timeline, spans):
    report = {'hosts': list(HOSTS), 'spans': {}}
    lines = ["link report: bytes over each host's veth (read on the bridge side), MB/s",
             '"sent": from the host onto the bridge; "recv": from the bridge to the host;',
             'per wall s: what this machine carried; per sim s: what a real-time run carries',
             '']
    for name, (w0, w1) in spans.items():
        if not rows or w1 <= w0:
            continue
        c0, c1 = at(rows, w0), at(rows, w1)
        sim, s0, s1 = sim_span(timeline, w0, w1)
        wall = w1 - w0
        rtf = sim / wall if wall > 0 and sim > 0 else math.nan
        span = {'wall_s': wall, 'sim_s': sim, 'sim_start': s0, 'sim_end': s1,
                'real_time_factor': rtf, 'links': {}}
        lines.append(f'{name}: {wall:.1f} s of wall time, {sim:.2f} s of sim time (sim '
                     f'{s0:.2f} -> {s1:.2f} s{", resets between" if s1 - s0 < sim - 0.5 else ""}'
                     f'), real-time factor {rtf:.3f}')
        lines.append('  host       sent/wall s  recv/wall s   sent/sim s   recv/sim s'
                     '    sent [MB]    recv [MB]')
        for k, host in enumerate(HOSTS):
            sent, recv = c1[2 * k] - c0[2 * k], c1[2 * k + 1] - c0[2 * k + 1]
            link = {'sent_bytes': sent, 'received_bytes': recv,
                    'sent_per_wall_s': sent / wall, 'received_per_wall_s': recv / wall,
                    # (per sim s only over a span where sim time went on: not an outage
                    # under the lockstep wait, where it stands still)
                    'sent_per_sim_s': sent / sim if sim > 0.5 else math.nan,
                    'received_per_sim_s': recv / sim if sim > 0.5 else math.nan}
            span['links'][host] = link
            lines.append(f'  {host:9s} {mb(link["sent_per_wall_s"])}     '
                         f'{mb(link["received_per_wall_s"])}     '
                         f'{mb(link["sent_per_sim_s"])}     {mb(link["received_per_sim_s"])}'
                         f'     {mb(sent)}     {mb(recv)}')
        report['spans'][name] = span
        lines.append('')
    return report, lines


def speed(row):
    return max(abs(row[f'qd_{j}']) for j in JOINTS)


def moved(a, b):
    return max(abs(a[f'q_{j}'] - b[f'q_{j}']) for j in JOINTS)


def log_lines(path, words, w0, w1):
    """Lines of a node's log that hold one of the words, stamped between wall times w0, w1."""
    hits = []
    if not path.is_file():
        return hits
    for line in path.read_text(errors='replace').split('\n'):
        if not any(w in line for w in words):
            continue
        try:  # rclpy's format: [LEVEL] [wall stamp] [node]: text
            stamp = float(line.split('] [', 1)[1].split(']', 1)[0])
        except (IndexError, ValueError):
            continue
        if w0 <= stamp <= w1:
            hits.append(line.strip())
    return hits


def cut_report(events, timeline, spans, logs):
    """What the timeline and the logs show from the cut to the end of the first load."""
    cut = events.get('cut') or {}
    if not cut:
        return None, []
    end = spans.get('load1', [0, math.inf])[1]
    up = cut.get('up_wall', end)
    during = [r for r in timeline if cut['down_wall'] <= r['wall'] <= up]
    after = [r for r in timeline if cut['down_wall'] <= r['wall'] <= end]
    res = {'down_sim': cut['down_sim'], 'up_sim': cut.get('up_sim'),
           'outage_wall_s': up - cut['down_wall'],
           'sim_s_during_outage': cut.get('up_sim', math.nan) - cut['down_sim'],
           'motion_start_sim': events.get('motion_start_sim')}
    if after:
        # The arm at the cut: the newest joint state heard before it (rows come every 0.05 s).
        first = ([r for r in timeline if r['wall'] <= cut['down_wall']] or after)[-1]
        res['swing_rate_at_cut'] = first['qd_swing']
        res['speed_at_cut'] = speed(first)
        rest = next((r for r in during if speed(r) < REST), None)
        res['at_rest_in_outage_sim'] = rest['sim'] if rest else None
        res['stop_time_s'] = rest['sim'] - cut['down_sim'] if rest else None
        res['swing_after_cut_rad'] = rest['q_swing'] - first['q_swing'] if rest else None
        held = [r for r in during if rest and r['sim'] >= rest['sim']]
        res['held_drift_rad'] = max((moved(r, rest) for r in held), default=None)
        before_up = [r for r in timeline if r['wall'] <= up]
        res['speed_at_link_up'] = speed(before_up[-1]) if before_up else None
        res['joint_states_in_outage'] = len(during)
        res['bucket_truck_min'] = min(r['bucket_truck'] for r in after)
        res['arm_truck_min'] = min(r['arm_truck'] for r in after)
        res['contacts_max'] = max(int(r['contacts']) for r in after)
    res['control_states'] = [s for s in events.get('statuses', [])
                             if cut['down_wall'] - 1.0 <= s['wall'] <= end][:8]
    # After the link is back: an arm the brakes had stopped must stay where they stopped it
    # until control takes a new plan (the load, or its return, planned again from there).
    res['stopped_in_outage'] = bool(after) and res['at_rest_in_outage_sim'] is not None
    if res['stopped_in_outage']:
        rest_row = next(r for r in during if speed(r) < REST)
        new_plan = next((s['wall'] for s in events.get('statuses', [])
                         if s['wall'] > up and s['state'] == 'executing'), end)
        back = [r for r in timeline if up <= r['wall'] <= min(new_plan, end)]
        res['moved_after_link_back_rad'] = max((moved(r, rest_row) for r in back), default=0.0)
        res['held_after_link_back'] = res['moved_after_link_back_rad'] <= HELD
        heard = [s for s in events.get('statuses', []) if s['wall'] >= up]
        res['first_state_after_link_back'] = heard[0]['state'] if heard else None
    notes = {}
    for name, words in (('physics', ('lockstep', 'brake')),
                        ('control', ('watchdog:', 'joint states are back', 'aborted',
                                     'jumped')),
                        ('task', ('fail', 'abort', 'watchdog', 'stop'))):
        notes[name] = log_lines(Path(logs) / f'{name}.log', words, cut['down_wall'] - 1.0,
                                end)[:4]
    res['log_lines'] = notes

    def f(v, d=3):
        return 'n/a' if v is None or (isinstance(v, float) and math.isnan(v)) else f'{v:.{d}f}'
    lines = [f'cut: the robot link down at sim {f(res["down_sim"])} s '
             f'({f(cut.get("at_after_motion_start"), 2)} s into the load motion), up after '
             f'{f(res["outage_wall_s"], 2)} s of wall time at sim {f(res["up_sim"])} s: sim time '
             f'went on {f(res["sim_s_during_outage"])} s during the outage (heard at the station)']
    if after:
        lines.append(f'  at the cut: swing {f(res["swing_rate_at_cut"])} rad/s (fastest joint '
                     f'{f(res["speed_at_cut"])} rad/s)')
        if res['at_rest_in_outage_sim'] is not None:
            lines.append(f'  stopped (every joint < {REST} rad/s) {f(res["stop_time_s"], 2)} s '
                         f'of sim time after the cut; the swing moved '
                         f'{f(res["swing_after_cut_rad"])} rad after it; then held until the '
                         f'link came back: no joint moved more than '
                         f'{f(res["held_drift_rad"], 4)} rad')
        else:
            lines.append('  the arm did not come to rest during the outage: fastest joint '
                         f'{f(res["speed_at_link_up"])} rad/s in the last joint state before '
                         'the link came back' + ('' if during else ' (none came during the '
                                                 'outage: sim time stood still)'))
        if res['stopped_in_outage']:
            lines.append(
                f'  after the link came back (control first said '
                f'{res["first_state_after_link_back"]}): ' + (
                    f'held where the brakes stopped it, no joint moved more than '
                    f'{f(res["moved_after_link_back_rad"], 4)} rad until a new plan'
                    if res['held_after_link_back'] else
                    f'NOT HELD: the arm moved up to {f(res["moved_after_link_back_rad"])} rad '
                    'on a joint before any new plan: control resumed the interrupted plan at '
                    'the time its clock had reached (docs/MULTIHOST.md)'))
        lines.append(f'  from the cut to the end of the load: bucket-truck '
                     f'{f(res["bucket_truck_min"])} m, arm-truck {f(res["arm_truck_min"])} m, '
                     f'contacts {res["contacts_max"]}')
    for s in res['control_states']:
        when = 'after the link came back' if s['wall'] >= up else 'before the cut' \
            if s['wall'] < cut['down_wall'] else 'during the outage'
        lines.append(f'  control {s["state"]} (stamp {s["stamp"]:.3f} s, heard {when}): '
                     f'{s["message"][:160]}')
    for name, hits in notes.items():
        for h in hits:
            lines.append(f'  {name}.log: {h[:220]}')
    return res, lines


def main():
    ap = argparse.ArgumentParser(description=__doc__.split('\n')[0])
    ap.add_argument('--counters', required=True)
    ap.add_argument('--timeline', required=True)
    ap.add_argument('--spans', required=True)
    ap.add_argument('--events', required=True)
    ap.add_argument('--out', required=True)
    ap.add_argument('--loads', type=int, default=1)
    ap.add_argument('--setup', default='multicast')
    ns = ap.parse_args()
    out = Path(ns.out)
    rows = load_counters(ns.counters)
    timeline = load_timeline(ns.timeline)
    spans = json.loads(Path(ns.spans).read_text())
    events = json.loads(Path(ns.events).read_text()) if Path(ns.events).is_file() else {}
    cut = events.get('cut') or {}
    if cut.get('up_wall'):
        spans['outage'] = [cut['down_wall'], cut['up_wall']]
    link, link_lines = link_report(rows, timeline, spans)
    (out / 'link.json').write_text(json.dumps(link, indent=1))
    (out / 'link.txt').write_text('\n'.join(link_lines) + '\n')
    cut, cut_lines = cut_report(events, timeline, spans, out / 'logs')
    loads = []
    lines = [f'three hosts ({ns.setup} discovery), {ns.loads} load(s)']
    for k in range(1, ns.loads + 1):
        path = out / f'load{k}' / 'summary.json'
        s = json.loads(path.read_text()) if path.is_file() else {}
        load = {'load': k, 'success': bool(s.get('success')),
                'contacts': s.get('max_contacts'), 'failed_step': s.get('failed_step'),
                'reasons': s.get('reasons', []), 'least_clearance': s.get('least_clearance'),
                'delivered': s.get('delivered'), 'cycle_time_s': s.get('cycle_time_s'),
                'wall_time': s.get('wall_time')}
        loads.append(load)
        lines.append(f'load {k}: {"SUCCESS" if load["success"] else "FAILED"}'
                     + (f' at {load["failed_step"]}' if not load['success'] else '')
                     + f', contacts {load["contacts"]}, bucket-truck clearance '
                     f'{load["least_clearance"]}, delivered {load["delivered"]}, cycle '
                     f'{load["cycle_time_s"]} s of sim time'
                     + ''.join(f'\n  why: {r}' for r in load['reasons']))
    ok = bool(loads) and all(ld['contacts'] == 0 for ld in loads) and loads[-1]['success']
    held = cut is None or not cut.get('stopped_in_outage') or cut['held_after_link_back']
    ok = ok and held
    lines += cut_lines
    lines.append(f'verdict: {"OK" if ok else "NOT OK"} (every load 0 contacts, the last one '
                 'succeeded' + (', an arm stopped by the outage held after it)' if cut else ')'))
    summary = {'setup': ns.setup, 'ok': ok, 'loads': loads, 'cut': cut, 'link': link}
    (out / 'netns_summary.json').write_text(json.dumps(summary, indent=1))
    (out / 'netns_summary.txt').write_text('\n'.join(lines) + '\n')
    print('\n' + '\n'.join(link_lines) + '\n' + '\n'.join(lines), flush=True)
    return 0 if ok else 1


if __name__ == '__main__':
    sys.exit(main())
PY
}
