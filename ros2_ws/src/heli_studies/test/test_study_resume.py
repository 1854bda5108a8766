"""Resumable, traceable studies: an interrupted study resumed in its folder gives the uninterrupted
study's table and summary row for row; a folder of another study is refused, untouched; Ctrl-C on
`heli_study` (SIGINT to its whole process group, Dask workers included) keeps what is done, prints one
line with the command that resumes and exits with 130; summary.json names its provenance; --dashboard
serves Dask's dashboard."""

import importlib.metadata
import json
import os
import platform
import shlex
import signal
import subprocess
import sys
import time
import urllib.request
from pathlib import Path

import pandas as pd
import pytest
import yaml

from heli_runtime.config_schema import ConfigError

from heli_studies.cli import main as cli_main
from heli_studies.engine import DaskEngine, SerialEngine
from heli_studies.spec import load_study, plan_runs
from heli_studies.store import RUNS_FILE, base_hash, core_version, plans_hash
from heli_studies.study import StudyInterrupted, run_study

REPO = Path(__file__).resolve().parents[4]
SHORT = {'duration': 2.0, 'metrics.window': 1.0}
DRAWS = {'model.*': {'relative': 20}, 'model.rotor_speed': {'uniform': [20.0, 60.0]},
         'noise.snr_db': {'uniform': [40.0, 60.0]}, 'noise.seed': 'run_seed'}
COMPARE = {'kind': 'compare', 'name': 'resume_compare', 'seed': 8, 'runs': 4, 'chunk': 3, 'set': SHORT,
           'draws': DRAWS, 'variants': {'rise_sdu': {}, 'pid': {'controller.variant': 'pid'}}}
# What differs between two runs of the same study: the wall time and where the rows came from.
RUN_DEPENDENT = ('wall_time_s', 'runs_per_s', 'provenance')


class InterruptAfter:
    """The serial engine, with a KeyboardInterrupt after `chunks` completed chunks (as a Ctrl-C then)."""

    name, workers = 'serial', 1

    def __init__(self, chunks):
        self.chunks = chunks

    def map(self, fn, items, sizes=None, on_done=None, on_result=None):
        def result(i, rows):
            on_result(i, rows)
            if i + 1 == self.chunks:
                raise KeyboardInterrupt
        return SerialEngine().map(fn, items, sizes, on_done, result)

    def describe(self):
        return 'serial (interrupted)'

    def close(self):
        pass


def without_run_dependent(summary):
    return {k: v for k, v in summary.items() if k not in RUN_DEPENDENT}


def run_lines(out_dir):
    return (Path(out_dir) / RUNS_FILE).read_text().splitlines()[1:]


def assert_same_study(resumed, uninterrupted):
    pd.testing.assert_frame_equal(resumed.table, uninterrupted.table, check_exact=True)
    assert (resumed.out_dir / 'runs.csv').read_bytes() == (uninterrupted.out_dir / 'runs.csv').read_bytes()
    on_disk = [json.loads((r.out_dir / 'summary.json').read_text()) for r in (resumed, uninterrupted)]
    assert without_run_dependent(on_disk[0]) == without_run_dependent(on_disk[1])


@pytest.fixture(scope='module')
def uninterrupted(tmp_path_factory):
    return run_study(COMPARE, engine='serial', out=tmp_path_factory.mktemp('whole'), report=False)


def test_interrupted_then_resumed_equals_uninterrupted(uninterrupted, tmp_path):
    out = tmp_path / 'study'
    with pytest.raises(StudyInterrupted) as stop:
        run_study(COMPARE, engine_object=InterruptAfter(2), out=out, report=False)
    assert (stop.value.kept, stop.value.total, stop.value.out_dir) == (6, 8, out)
    assert len(run_lines(out)) == 6 and not (out / 'runs.csv').exists()
    # A hard kill may leave the last line cut short: it is ignored, and the next append starts anew.
    with open(out / RUNS_FILE, 'a') as fh:
        fh.write('{"key": "0123')
    notes = []
    resumed = run_study(COMPARE, engine='serial', out=out, report=False, resume=True, notify=notes.append)
    assert notes == [f'resume: 6 of 8 runs kept from {out / RUNS_FILE}, 2 to fly']
    assert resumed.kept == 6
    assert resumed.summary['provenance']['runs_flown'] == 2
    assert resumed.summary['provenance']['runs_kept_from_before'] == 6
    assert_same_study(resumed, uninterrupted)
    assert len(run_lines(out)) == 8 and all(json.loads(line)['core'] == core_version() for line in run_lines(out))
    # Resuming a finished study flies nothing and writes the same outputs again.
    again = run_study(COMPARE, engine='serial', out=out, report=False, resume=True)
    assert again.kept == 8 and again.summary['runs_per_s'] is None
    assert_same_study(again, uninterrupted)


def test_resume_refuses_another_studys_folder(tmp_path, capsys):
    out = tmp_path / 'alpha'
    alpha = {**COMPARE, 'name': 'alpha', 'runs': 2}
    run_study(alpha, engine='serial', out=out, report=False, progress=False)
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    beta_file = tmp_path / 'beta.yaml'
    beta = {**COMPARE, 'name': 'beta', 'runs': 1, 'set': {**SHORT, 'duration': 1.5}}
    beta_file.write_text(yaml.safe_dump(beta))
    a, b = load_study(alpha), load_study(str(beta_file))
    expected = (f"error: --resume: {out} holds another study's runs (name 'alpha' there, 'beta' here; "
                f'base scenario hash {base_hash(a)[:12]} there, {base_hash(b)[:12]} here; runs 4 there, 2 here; '
                f'plans hash {plans_hash(plan_runs(a))[:12]} there, {plans_hash(plan_runs(b))[:12]} here); '
                'nothing was changed there')
    assert cli_main([str(beta_file), '--engine', 'serial', '--out', str(out), '--resume', '--no-report']) == 2
    captured = capsys.readouterr()
    assert captured.err.splitlines() == [expected] and captured.out == ''
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    # Tuning is not resumable: refused before anything runs.
    tune = {'kind': 'tune', 'seed': 1, 'runs': 1, 'validation_runs': 1, 'set': SHORT,
            'search': {'controller.k[2]': [1.0, 8.0]}}
    with pytest.raises(ConfigError, match=r'^--resume: a tune study cannot be resumed \(the runs it flies follow '
                                          r'the state of its optimiser, which is not kept\); run it again '
                                          r'without --resume$'):
        run_study(tune, engine='serial', out=tmp_path / 'tune', resume=True)
    assert not (tmp_path / 'tune').exists()


def test_ctrl_c_keeps_what_is_done_and_prints_the_resume_command(tmp_path):
    study_file = tmp_path / 'ctrl_c.yaml'
    study = {'kind': 'monte_carlo', 'name': 'ctrl_c', 'seed': 21, 'runs': 600, 'chunk': 3, 'set': SHORT,
             'draws': DRAWS}
    study_file.write_text(yaml.safe_dump(study))
    out = tmp_path / 'out'
    args = [str(study_file), '--workers', '2', '--out', str(out), '--no-report']
    # A session of its own: SIGINT to its process group is what a Ctrl-C at the terminal does.
    proc = subprocess.Popen([sys.executable, '-m', 'heli_studies.cli', *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline and proc.poll() is None:
            if (out / RUNS_FILE).exists() and len(run_lines(out)) >= 6:
                break
            time.sleep(0.02)
        assert proc.poll() is None, 'the study ended before it could be interrupted'
        os.killpg(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    kept = len(run_lines(out))
    assert 6 <= kept < 600
    command = shlex.join(['./heli', 'study', *args, '--resume'])
    assert stderr.splitlines() == [f'interrupted: {kept} of 600 runs kept in {out}; resume with: {command}']
    assert 'Traceback' not in stdout + stderr and stdout == ''
    assert proc.returncode == 130
    assert not (out / 'runs.csv').exists()

    # The printed command resumes it; the result is the uninterrupted study's.
    assert cli_main(shlex.split(command)[2:]) == 0
    run_study(str(study_file), engine='serial', out=tmp_path / 'whole', report=False)
    assert (out / 'runs.csv').read_bytes() == (tmp_path / 'whole' / 'runs.csv').read_bytes()
    summary = json.loads((out / 'summary.json').read_text())
    assert summary['provenance']['runs_kept_from_before'] == kept
    assert without_run_dependent(summary) == without_run_dependent(
        {**json.loads((tmp_path / 'whole' / 'summary.json').read_text()), 'engine': summary['engine']})


def test_summary_names_its_provenance(uninterrupted):
    summary = json.loads((uninterrupted.out_dir / 'summary.json').read_text())
    p = summary['provenance']
    head = subprocess.run(['git', '-C', str(REPO), 'rev-parse', 'HEAD'], capture_output=True, text=True,
                          check=True).stdout.strip()
    assert p['git']['revision'] == head and len(head) == 40
    assert isinstance(p['git']['dirty'], bool)
    assert p['python'] == platform.python_version()
    for name in ('numpy', 'numba', 'scipy', 'pandas', 'dask', 'distributed', 'SALib'):
        assert p['packages'][name] == importlib.metadata.version(name)
    import numpy
    assert p['packages']['numpy'] == numpy.__version__
    assert p['engine'] == summary['engine'] == 'serial (this process)'
    assert p['core'] == summary['core']
    # The core version is the digest the compiled kernel's cache folder is named after.
    from heli_offline.fast_simulation import KERNEL_CACHE
    assert p['core_version'] == 'numba-' + Path(KERNEL_CACHE).name.rsplit('-', 1)[1]
    assert (p['runs_flown'], p['runs_kept_from_before']) == (8, 0)


def test_dashboard_is_served_when_asked():
    engine = DaskEngine(workers=1, dashboard=True)
    try:
        url = engine.dashboard_url
        assert url.startswith('http://127.0.0.1:') and url.endswith('/status')
        with urllib.request.urlopen(url.rsplit('/', 1)[0] + '/health', timeout=30) as reply:
            assert reply.read() == b'ok'
    finally:
        engine.close()
