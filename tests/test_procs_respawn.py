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
