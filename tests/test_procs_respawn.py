"""scripts/lib/procs.sh's supervision (procs_start --respawn), with plain processes (no ROS).

A child that exits by itself is started again with the delays 0.5, 1, 2 ... s, each restart a
line in its log and counted in NAME.restarts; a child killed by a signal too. procs_stop ends
a supervised child without a restart, and nothing is left over. The waits are on the files the
supervisor writes; the wall-time bounds only end a hung test.
"""
import os
from pathlib import Path
import signal
import subprocess
import sys
import time
import uuid

from graph import ROOT

SCRIPT = r'''
set -euo pipefail
source "$ROOT/scripts/lib/procs.sh"
export PROCS_LOG_DIR="$1"
procs_start --respawn flaky bash -c 'echo "started $MARK"; exit 3'
procs_start --respawn steady bash -c 'echo "started $MARK"; exec sleep 1000'
procs_start plain bash -c 'exec sleep 1000'
trap 'procs_stop; echo stopped >> "$PROCS_LOG_DIR/done"; exit 0' TERM
while :; do sleep 0.1; done
'''


def wait_for(predicate, timeout: float, what: str) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if predicate():
            return
        time.sleep(0.05)
    raise AssertionError(f'timed out waiting for {what}')


def marked(mark: str):
    pids = []
    for entry in Path('/proc').iterdir():
        if entry.name.isdigit():
            try:
                if f'MARK={mark}'.encode() in (entry / 'environ').read_bytes().split(b'\0'):
                    pids.append(int(entry.name))
            except OSError:
                pass
    return pids


def count(logs: Path, name: str) -> int:
    try:
        return int((logs / f'{name}.restarts').read_text().strip() or 0)
    except (OSError, ValueError):
        return -1


def test_respawn_backoff_count_and_a_clean_stop(tmp_path):
    logs = tmp_path / 'logs'
    mark = uuid.uuid4().hex
    env = dict(os.environ, ROOT=str(ROOT), MARK=mark)
    proc = subprocess.Popen(['bash', '-c', SCRIPT, 'procs_test', str(logs)], env=env,
                            start_new_session=True)
    try:
        wait_for(lambda: count(logs, 'flaky') >= 3, 60.0, 'three restarts of flaky')
        log = (logs / 'flaky.log').read_text()
        assert 'flaky exited by itself (status 3)' in log
        for k, delay in ((1, '0.5'), (2, '1'), (3, '2')):
            assert f'restart {k} in {delay} s' in log, log
        assert log.count(f'started {mark}') >= 3
        # A SIGKILL from outside is a restart too.
        wait_for(lambda: count(logs, 'steady') == 0 and (logs / 'steady.pid').is_file(),
                 30.0, 'steady started')
        first = int((logs / 'steady.pid').read_text())
        os.kill(first, signal.SIGKILL)
        wait_for(lambda: count(logs, 'steady') == 1, 30.0, 'steady restarted')
        wait_for(lambda: int((logs / 'steady.pid').read_text()) != first, 30.0, 'a new pid')
        assert 'steady exited by itself (status 137)' in (logs / 'steady.log').read_text()
        assert not (logs / 'plain.restarts').exists()
        # procs_stop: every child ends, none is started again.
        os.kill(proc.pid, signal.SIGTERM)
        proc.wait(60.0)
        assert (logs / 'done').read_text() == 'stopped\n'
        assert marked(mark) == [], 'processes left over (a supervisor would restart its child)'
    finally:
        for pid in marked(mark):
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)


CLIENT_SCRIPT = r'''
set -euo pipefail
source "$ROOT/scripts/lib/procs.sh"
source "$ROOT/scripts/lib/graph.sh"
export PROCS_LOG_DIR="$1"
graph_traps
procs_start --respawn node bash -c 'exec sleep 1000'
rc=0
graph_client "$PY" -c 'import os, time
from excavator_common.spin import background_node
with background_node("client_test"):
    open(os.environ["PROCS_LOG_DIR"] + "/client.up", "w").close()
    while True:
        time.sleep(0.05)' || rc=$?
echo "the client ended by itself" > "$PROCS_LOG_DIR/done"
exit "$rc"
'''


def test_a_sigterm_to_the_script_ends_its_client_and_its_graph_at_once(tmp_path):
    """graph_client: a SIGTERM to the script (a user's kill, a CI timeout) stops the client
    and every child within the stop's grace, not after the client's own end (bash runs a trap
    only after its foreground command: an evaluation went on for all its loads). The client is
    an rclpy one, as every client of the graph is (background_node): started in the background
    by a script it inherits SIGINT ignored, and rclpy's SIGTERM handling left it running."""
    logs = tmp_path / 'logs'
    mark = uuid.uuid4().hex
    env = dict(os.environ, ROOT=str(ROOT), MARK=mark, PROCS_GRACE='5', PY=sys.executable)
    proc = subprocess.Popen(['bash', '-c', CLIENT_SCRIPT, 'client_test', str(logs)], env=env,
                            start_new_session=True)
    try:
        wait_for(lambda: (logs / 'client.up').exists() and (logs / 'node.pid').is_file(),
                 60.0, 'the client and the node started')
        assert len(marked(mark)) >= 3      # the script, the supervisor, the node, the client
        os.kill(proc.pid, signal.SIGTERM)  # the script alone, as `kill PID` does
        assert proc.wait(30.0) == 143
        assert not (logs / 'done').exists(), 'the client was waited for to its end'
        wait_for(lambda: marked(mark) == [], 10.0, 'every process of the script ended')
    finally:
        for pid in marked(mark):
            os.kill(pid, signal.SIGKILL)
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
