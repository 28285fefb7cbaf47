"""The RSS sampler over real processes (a supervised tree like procs.sh's), and its judgement."""
import subprocess
import sys
import time

from excavator_bringup import rss


def test_sample_names_each_program_of_a_tree_and_leaves_shells_out(tmp_path):
    # A start script (a shell) that runs a Python program holding 40 MiB.
    script = tmp_path / 'holder.py'
    script.write_text('import time\nb = bytearray(40 * 2**20)\nb[::4096] = b"x" * len(b[::4096])'
                      '\nopen(__file__ + ".up", "w").close()\ntime.sleep(60)\n')
    child = subprocess.Popen(['bash', '-c', f'{sys.executable} {script}; true'])
    try:
        (tmp_path / 'worker.pid').write_text(f'{child.pid}\n')
        deadline = time.monotonic() + 30
        while not (tmp_path / 'holder.py.up').exists():
            assert time.monotonic() < deadline, 'the holder did not start'
            time.sleep(0.05)
        got = rss.sample(tmp_path, extra=[child.pid])
        assert 'worker/holder.py' in got, got
        assert got['worker/holder.py'] > 40.0
        assert not any(k.endswith('/bash') for k in got), got    # the shell is left out
    finally:
        child.kill()
        subprocess.run(['pkill', '-f', str(script)], check=False)
        child.wait()


def test_a_pid_file_of_a_process_that_ended_is_passed_over(tmp_path):
    p = subprocess.Popen(['true'])
    p.wait()
    (tmp_path / 'gone.pid').write_text(f'{p.pid}\n')
    (tmp_path / 'bad.pid').write_text('not a pid\n')
    assert rss.sample(tmp_path) == {}


def test_flatness_is_the_spread_over_the_reference_from_the_start_sample():
    f = rss.flatness({'a': [50.0, 100.0, 104.0, 98.0, None, 106.0],
                      'b': [None, None, None]}, start=1)
    assert f['a']['ref_mib'] == 100.0
    assert abs(f['a']['spread'] - 0.08) < 1e-12
    assert f['a']['n'] == 4
    assert 'b' not in f
