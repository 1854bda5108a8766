"""The same table, row for row, whatever the engine: serial, a LocalCluster of 2 worker processes, a
`dask scheduler` and `dask worker` started as separate processes, the same on three network namespaces
standing in for hosts (docs/studies.md's recipe), and a cluster that loses a worker (SIGKILL) in the middle
of a study."""

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
import yaml

from heli_studies.batch import execute
from heli_studies.engine import DaskEngine, SerialEngine
from heli_studies.spec import load_study, plan_runs
from heli_studies.study import run_study

SRC = Path(__file__).resolve().parents[2]
STUDY = {'kind': 'monte_carlo', 'seed': 17, 'runs': 6, 'chunk': 2,
         'set': {'duration': 2.0, 'metrics.window': 1.0},
         'draws': {'model.*': {'relative': 20}, 'model.rotor_speed': {'uniform': [20.0, 60.0]},
                   'noise.snr_db': {'uniform': [40.0, 60.0]}, 'disturbance.seed': {'integer': [0, 1000]},
                   'noise.seed': 'run_seed'}}


@pytest.fixture(scope='module')
def serial_table(tmp_path_factory):
    return run_study(STUDY, engine='serial', out=tmp_path_factory.mktemp('serial'), report=False).table


@pytest.fixture(scope='module')
def local_cluster():
    engine = DaskEngine(workers=2)
    yield engine
    engine.close()


def assert_same_rows(a, b):
    assert list(a.columns) == list(b.columns)
    assert len(a) == len(b)
    pd.testing.assert_frame_equal(a.reset_index(drop=True), b.reset_index(drop=True), check_exact=True)


def test_serial_equals_local_cluster(serial_table, local_cluster, tmp_path):
    assert local_cluster.workers == 2
    result = run_study(STUDY, engine_object=local_cluster, out=tmp_path, report=False)
    assert_same_rows(result.table, serial_table)
    assert result.summary['engine'] == 'dask distributed, LocalCluster, 2 worker(s)'
    # Another chunking gives the same rows too.
    again = run_study({**STUDY, 'chunk': 3}, engine_object=local_cluster, out=tmp_path / 'b', report=False)
    assert_same_rows(again.table, serial_table)


def _worker_filters_heartbeat_and_other_errors():
    import logging
    logger = logging.getLogger('distributed.worker')

    def passes(text):
        return bool(logger.filter(logging.LogRecord('distributed.worker', logging.ERROR, __file__, 1, text, None,
                                                    None)))
    return passes('Failed to communicate with scheduler during heartbeat.'), passes('Compute Failed')


def test_local_cluster_workers_drop_only_the_error_of_a_scheduler_gone(local_cluster):
    """worker_plugins.QuietLocalSchedulerLoss: a LocalCluster's scheduler lives in the study's process, so a
    heartbeat that cannot reach it only means that the study is closing the cluster (after a Ctrl-C: the
    error and its traceback printed under the study's one line). Every worker drops that record and no
    other."""
    verdicts = local_cluster.client.run(_worker_filters_heartbeat_and_other_errors)
    assert len(verdicts) == 2 and set(verdicts.values()) == {(False, True)}, verdicts


def test_worker_killed_mid_study_gives_the_same_table(local_cluster):
    """A worker SIGKILLed after the first results: Dask reruns its lost tasks, the nanny restarts it."""
    study = load_study({**STUDY, 'runs': 12, 'chunk': 1, 'set': {'duration': 5.0, 'metrics.window': 2.0}})
    plans = plan_runs(study)
    expected = execute(study, plans, SerialEngine())
    pids = local_cluster.worker_pids()
    assert len(pids) == 2
    killed = []

    def on_done(n):
        done = on_done.count = getattr(on_done, 'count', 0) + n
        if not killed:
            victim = sorted(pids.values())[0]
            os.kill(victim, signal.SIGKILL)
            killed.append((victim, done))

    rows = execute(study, plans, local_cluster, progress=on_done)
    assert killed and killed[0][1] < len(plans), 'the worker was killed before the study ended'
    assert pd.DataFrame(rows).equals(pd.DataFrame(expected))
    # The nanny brought a fresh worker process back.
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        now = local_cluster.worker_pids()
        if len(now) == 2:
            break
        time.sleep(0.5)
    assert len(now) == 2 and killed[0][0] not in now.values()


def _interrupt(procs):
    """SIGINT to the Dask processes `procs`, the last started first; one still running 20 s later is killed."""
    for p in reversed(procs):
        p.send_signal(signal.SIGINT)
    for p in reversed(procs):
        try:
            p.wait(timeout=20)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait()


def test_separate_scheduler_and_worker_processes(serial_table, tmp_path):
    env = dict(os.environ)
    packages = ('heli_runtime', 'heli_sim', 'heli_control', 'heli_offline', 'heli_studies')
    env['PYTHONPATH'] = os.pathsep.join([str(SRC / p) for p in packages] + [env.get('PYTHONPATH', '')])
    dask = [sys.executable, '-m', 'distributed.cli.dask_scheduler']
    sched_file = tmp_path / 'scheduler.json'
    procs = [subprocess.Popen(dask + ['--host', '127.0.0.1', '--port', '0', '--no-dashboard',
                                      '--scheduler-file', str(sched_file)], env=env,
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)]
    try:
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        address = json.loads(sched_file.read_text())['address']
        assert address.startswith('tcp://127.0.0.1:')
        procs.append(subprocess.Popen([sys.executable, '-m', 'distributed.cli.dask_worker', address,
                                       '--nworkers', '2', '--nthreads', '1', '--no-dashboard'], env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        engine = DaskEngine(scheduler=address)
        try:
            engine.client.wait_for_workers(2, timeout=90)
            result = run_study(STUDY, engine_object=engine, out=tmp_path / 'out', report=False)
        finally:
            engine.close()
        assert_same_rows(result.table, serial_table)
        assert result.summary['engine'].startswith(f'dask distributed, scheduler {address}')
    finally:
        _interrupt(procs)


def _netns_script():
    """scripts/netns_stack.py as a module (its Namespaces: a bridge and a namespace per host)."""
    import importlib.util
    path = SRC.parents[1] / 'scripts' / 'netns_stack.py'
    spec = importlib.util.spec_from_file_location('netns_stack', path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


NETNS = _netns_script()
NETNS_MISSING = (NETNS.namespaces_unavailable() if os.geteuid() == 0
                 else 'network namespaces need root (ip netns add)')


@pytest.mark.skipif(NETNS_MISSING is not None, reason=NETNS_MISSING or '')
def test_workers_on_other_hosts_as_docs_studies_md_says(serial_table, tmp_path):
    """docs/studies.md, "Workers on other machines", flown as written with three network namespaces on a
    bridge standing in for three hosts: `dask scheduler` on one, `dask worker tcp://HOST:8786 --nworkers 2
    --nthreads 1` on another, `./heli study FILE --scheduler tcp://HOST:8786` on a third, each in a shell that
    sourced scripts/env.sh. Its runs.csv is byte for byte the serial study's."""
    repo = SRC.parents[1]
    hosts = NETNS.Namespaces(f'd{os.getpid() % 100000}', roles=('sched', 'work', 'client'), subnet='10.214.0')
    address = f'tcp://{hosts.address("sched")}:8786'
    study_file = tmp_path / 'study.yaml'
    study_file.write_text(yaml.safe_dump(STUDY, sort_keys=False))   # the draws' order is the file's
    out = tmp_path / 'out'

    def on(host, command):
        return ['ip', 'netns', 'exec', hosts.name(host), 'bash', '-c',
                f'cd {repo} && source scripts/env.sh && exec {command}']

    procs = []
    try:
        hosts.build()
        sched_file = tmp_path / 'scheduler.json'   # written once the scheduler listens
        procs.append(subprocess.Popen(on('sched', f'dask scheduler --host {hosts.address("sched")} --port 8786 '
                                                  f'--no-dashboard --scheduler-file {sched_file}'),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        deadline = time.monotonic() + 60
        while not sched_file.exists() and time.monotonic() < deadline:
            time.sleep(0.2)
        assert sched_file.exists(), 'the scheduler did not start within 60 s'
        procs.append(subprocess.Popen(on('work', f'dask worker {address} --nworkers 2 --nthreads 1 '
                                                 '--no-dashboard'),
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        study = subprocess.run(on('client', f'./heli study {study_file} --scheduler {address} --out {out} '
                                            '--no-report --no-progress'),
                               capture_output=True, text=True, timeout=180)
        assert study.returncode == 0, study.stdout + study.stderr
        serial_csv = tmp_path / 'serial.csv'
        serial_table.to_csv(serial_csv, index=False)
        assert (out / 'runs.csv').read_text() == serial_csv.read_text()
        summary = json.loads((out / 'summary.json').read_text())
        assert summary['engine'].startswith(f'dask distributed, scheduler {address}'), summary['engine']
    finally:
        _interrupt(procs)
        hosts.delete()
    assert not [line for line in subprocess.run(['ip', 'netns', 'list'], capture_output=True,
                                                text=True).stdout.splitlines() if line.startswith(hosts.name(''))]
