"""One graph per ROS domain: the scripts that start a graph refuse a domain that another run holds.

This process holds a domain's lock file as every graph test does (graph.fresh_domain); a user's
run_demo.sh and evaluate.sh given that domain, by ROS_DOMAIN_ID or by --domain, must stop at
once with a message that names the domain, and start nothing (scripts/lib/domain.sh). The
scripts a test starts on its own domain carry EXCAVATOR_DOMAIN_HELD and go on: every other graph
test runs them so.
"""
import os
import signal
import subprocess

from graph import fresh_domain, processes_of, ROOT, ros_env


def _foreign_env(domain: int) -> dict:
    """The environment of a user's shell on `domain`: not the holder of its lock."""
    env = ros_env(domain)
    del env['EXCAVATOR_DOMAIN_HELD']
    return env


def _run(args: list, env: dict, timeout: float) -> subprocess.CompletedProcess:
    """Run a script; one that does not stop in `timeout` s (it went on to start a graph) is
    ended with SIGTERM, what it started with SIGKILL, and the test fails."""
    proc = subprocess.Popen(args, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGTERM)
        out, err = proc.communicate(timeout=120)
        for pid in processes_of(env):
            os.kill(pid, signal.SIGKILL)
        raise AssertionError(f'{args[0]} did not stop in {timeout:.0f} s on a held domain:\n'
                             f'{out[-2000:]}{err[-2000:]}')
    return subprocess.CompletedProcess(args, proc.returncode, out, err)


def _refused(proc, domain: int) -> None:
    assert proc.returncode == 1, proc.stdout[-2000:] + proc.stderr[-2000:]
    assert f'ROS domain {domain} is in use by another graph' in proc.stderr, proc.stderr


def test_run_demo_refuses_a_domain_that_a_test_holds(tmp_path):
    domain = fresh_domain()
    env = _foreign_env(domain)
    out = tmp_path / 'demo'
    # (setup.sh runs first: well under a second once the clone is set up, as CI's is)
    proc = _run([str(ROOT / 'scripts' / 'run_demo.sh'), '--out', str(out), '--no-video'],
                env, 180.0)
    _refused(proc, domain)
    assert not processes_of(env), 'run_demo.sh left processes behind'
    assert not (out / 'logs').exists() or not any((out / 'logs').iterdir()), \
        'a node was started on the held domain'


def test_evaluate_refuses_a_domain_given_by_option_or_environment(tmp_path):
    domain = fresh_domain()
    env = _foreign_env(domain)
    for args, out in ((['--domain', str(domain)], tmp_path / 'by_option'),
                      ([], tmp_path / 'by_env')):
        proc = _run([str(ROOT / 'scripts' / 'evaluate.sh'), '2', '--seed', '3',
                     '--out', str(out), *args], env, 180.0)
        _refused(proc, domain)
        assert not (out / 'poses.txt').exists(), 'evaluate.sh went on past the refusal'
    assert not processes_of(env)
