"""`./heli mutants`: does the suite catch defects? Two kinds, each flown in a scratch copy of the repository.

    ./heli mutants --list                     the curated defects, one line each
    ./heli mutants --curated [--only NAME]    apply each curated defect (heli_testing.curated_defects) and
                                              run the tests that should catch it
    ./heli mutants --library MODULE [...]     cosmic-ray's mutations of a decision module, with its tests
                                              (MODULE as in LIBRARY_TARGETS: law, sdu, checks, ...)

The scratch copy holds the working tree's files (git's tracked and untracked-but-not-ignored ones), so
what is tried is what is in the checkout, and the checkout is never written. Tests run in it with the
project's own `heli test`, on the copy's workspace (built once, a symlink install of the copy's sources). A curated
defect is caught when its tests fail (pytest exit status 1) and survives when they pass; any other
status (a snippet no longer in its file, a collection error), and a defect whose tests fail in the
copy without it too, is reported as broken, so a stale defect cannot pass for a caught one. Prints one
line per defect or module and the totals; exit status 0 when the goals are met (95 % of the curated
defects caught; 90 % of each module's library mutants killed).
Outside CI's time: a full run takes tens of minutes.
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from heli_testing.curated_defects import DEFECTS

ROOT = Path(__file__).resolve().parents[4]
CURATED_GOAL = 0.95
LIBRARY_GOAL = 0.90
# Decision modules and the unit tests that cover them (the library's mutants are run against these).
LIBRARY_TARGETS = {
    'law': ('ros2_ws/src/heli_control/heli_control/laws/rise/law.py', ('ros2_ws/src/heli_control/test/test_rise.py',)),
    'super_twisting': ('ros2_ws/src/heli_control/heli_control/laws/super_twisting/law.py',
                       ('ros2_ws/src/heli_control/test/test_super_twisting.py',)),
    'sdu': ('ros2_ws/src/heli_control/heli_control/sdu.py', ('ros2_ws/src/heli_control/test/test_sdu.py',)),
    'checks': ('ros2_ws/src/heli_control/heli_control/input_checks.py',
               ('ros2_ws/src/heli_control/test/test_controller_logic.py',)),
    'failsafe': ('ros2_ws/src/heli_control/heli_control/failsafe.py',
                 ('ros2_ws/src/heli_control/test/test_controller_logic.py',)),
    'schedules': ('ros2_ws/src/heli_control/heli_control/step_schedule.py',
                  ('ros2_ws/src/heli_control/test/test_controller_logic.py',)),
    'neutral': ('ros2_ws/src/heli_control/heli_control/neutral.py',
                ('ros2_ws/src/heli_control/test/test_bumpless_neutral.py',)),
    'signing': ('ros2_ws/src/heli_runtime/heli_runtime/signing.py', ('ros2_ws/src/heli_runtime/test/test_signing.py',)),
    'tick_schedule': ('ros2_ws/src/heli_runtime/heli_runtime/schedule.py',
                      ('ros2_ws/src/heli_runtime/test/test_schedule.py',)),
    'wire': ('ros2_ws/src/heli_runtime/heli_runtime/wire.py', ('ros2_ws/src/heli_runtime/test/test_wire.py',)),
    'msg_layout': ('ros2_ws/src/heli_runtime/heli_runtime/msg_layout.py',
                   ('ros2_ws/src/heli_runtime/test/test_wire.py',)),
}


def scratch_copy(folder):
    """The checkout's files (tracked, and untracked but not ignored) copied under `folder`, with the
    checkout's venv and genuine ROS 2 tools linked in and its workspace built (colcon's symlink install: the
    installed executables run the copy's sources, so a defect reaches tests that start processes too)."""
    listed = subprocess.run(['git', '-C', str(ROOT), 'ls-files', '-z', '--cached', '--others', '--exclude-standard'],
                            check=True, capture_output=True).stdout.split(b'\0')
    for name in filter(None, listed):
        source = ROOT / os.fsdecode(name)
        if source.is_file():
            target = Path(folder) / os.fsdecode(name)
            target.parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(source, target)
    for shared in ('.venv', '.ros2_tools'):
        if (ROOT / shared).exists():
            os.symlink(ROOT / shared, Path(folder) / shared)
    built = subprocess.run(['bash', str(Path(folder) / 'scripts' / 'setup.sh')], capture_output=True, text=True)
    if built.returncode != 0:
        raise SystemExit(f'mutants: the scratch copy did not build: {built.stderr.strip()[-600:]}')
    return Path(folder)


def apply(defect, root):
    """Write `defect` into the copy at `root`; returns the file's original text (to restore it)."""
    path = Path(root) / defect.path
    text = path.read_text(encoding='utf-8')
    count = text.count(defect.old)
    if count != 1:
        raise ValueError(f'defect {defect.name}: its snippet occurs {count} times in {defect.path} (expected once)')
    path.write_text(text.replace(defect.old, defect.new), encoding='utf-8')
    return text


def run_tests(root, tests, timeout):
    """pytest's exit status for `tests` in the copy at `root` (None on timeout) and the seconds it took."""
    started = time.monotonic()
    try:
        done = subprocess.run(test_command(root, tests), cwd=root, capture_output=True, text=True,
                              timeout=timeout, env=_scratch_environment())
        status = done.returncode
    except subprocess.TimeoutExpired:
        status = None
    return status, time.monotonic() - started


def test_command(root, tests):
    """pytest of `tests` in the copy at `root`, its workspace sourced (scripts/env.sh: no set-up, no build,
    which `heli test` would redo for every edited source)."""
    pytest = ' '.join(['python', '-m', 'pytest', '-x', '-q', '-p', 'no:cacheprovider', *tests])
    return ['bash', '-c', f"source '{Path(root) / 'scripts' / 'env.sh'}' && exec {pytest}"]


def _scratch_environment():
    """This environment without the checkout's workspace on its paths: the copy's `heli` sources its own."""
    env = dict(os.environ)
    for name in ('PYTHONPATH', 'AMENT_PREFIX_PATH', 'CMAKE_PREFIX_PATH', 'COLCON_PREFIX_PATH', 'PATH',
                 'LD_LIBRARY_PATH'):
        if name in env:
            kept = [p for p in env[name].split(os.pathsep) if not p.startswith(str(ROOT / 'ros2_ws'))]
            env[name] = os.pathsep.join(kept)
    return env


def verdict(status):
    return {0: 'SURVIVED', 1: 'caught'}.get(status, 'broken' if status is not None else 'timeout')


def curated(root, names, timeout):
    chosen = [d for d in DEFECTS if not names or d.name in names]
    unknown = set(names or ()) - {d.name for d in DEFECTS}
    if unknown:
        raise SystemExit(f"mutants: no curated defect named {', '.join(sorted(unknown))} (see --list)")
    results = []
    baselines = {}
    for defect in chosen:
        if defect.tests not in baselines:
            baselines[defect.tests] = run_tests(root, defect.tests, timeout)[0]
        if baselines[defect.tests] != 0:
            print(f'broken    {defect.name}: its tests fail without the defect too '
                  f'(pytest status {baselines[defect.tests]})', flush=True)
            results.append('broken')
            continue
        try:
            original = apply(defect, root)
        except ValueError as exc:
            print(f'broken    {defect.name}: {exc}', flush=True)
            results.append('broken')
            continue
        try:
            status, seconds = run_tests(root, defect.tests, timeout)
        finally:
            (Path(root) / defect.path).write_text(original, encoding='utf-8')
        results.append(verdict(status))
        print(f'{verdict(status):9} {defect.name} ({seconds:.0f} s): {defect.what}', flush=True)
    caught = results.count('caught')
    print(f'curated defects: {caught} of {len(results)} caught ({caught / max(1, len(results)):.0%}; goal '
          f'{CURATED_GOAL:.0%}); survived: {results.count("SURVIVED")}, broken or timed out: '
          f'{len(results) - caught - results.count("SURVIVED")}')
    return caught >= CURATED_GOAL * len(results)


def library(root, modules, timeout):
    """cosmic-ray's mutants of each module, killed or not by the module's tests."""
    met = True
    for name in modules:
        if name not in LIBRARY_TARGETS:
            raise SystemExit(f"mutants: no library target {name!r} (one of {', '.join(LIBRARY_TARGETS)})")
        module, tests = LIBRARY_TARGETS[name]
        config = Path(root) / f'cosmic-ray-{name}.toml'
        session = Path(root) / f'cosmic-ray-{name}.sqlite'
        script = Path(root) / f'run-tests-{name}.sh'
        script.write_text(test_command(root, tests)[2] + '\n', encoding='utf-8')
        config.write_text('[cosmic-ray]\n'
                          f'module-path = "{module}"\n'
                          f'timeout = {float(timeout)}\n'
                          'excluded-modules = []\n'
                          f'test-command = "bash {script}"\n'
                          '[cosmic-ray.distributor]\nname = "local"\n', encoding='utf-8')
        started = time.monotonic()
        for step in (['cosmic-ray', 'init', str(config), str(session)],
                     ['cosmic-ray', 'baseline', str(config)],
                     ['cosmic-ray', 'exec', str(config), str(session)]):
            done = subprocess.run(step, cwd=root, capture_output=True, text=True, env=_scratch_environment())
            if done.returncode != 0:
                print(f'broken    {name}: {" ".join(step[:2])} failed: {done.stderr.strip()[-400:]}')
                met = False
                break
        else:
            killed, total, survivors = _session_counts(session)
            rate = killed / total if total else 1.0
            met = met and rate >= LIBRARY_GOAL
            print(f'{name}: {killed} of {total} mutants killed ({rate:.0%}; goal {LIBRARY_GOAL:.0%}) in '
                  f'{time.monotonic() - started:.0f} s ({module})')
            for line in survivors:
                print(f'  survived: {line}')
    return met


def _session_counts(session):
    """(killed, total, survivors described) from a cosmic-ray session database."""
    import sqlite3
    with sqlite3.connect(session) as db:
        rows = db.execute('SELECT m.module_path, m.operator_name, m.occurrence, m.start_pos_row, r.test_outcome '
                          'FROM mutation_specs m JOIN work_results r ON m.job_id = r.job_id').fetchall()
    survivors = [f'{path}:{row} {operator} #{occurrence}' for path, operator, occurrence, row, outcome in rows
                 if str(outcome).lower().endswith('survived')]
    return len(rows) - len(survivors), len(rows), survivors


def main(argv=None):
    parser = argparse.ArgumentParser(prog='heli mutants', description=__doc__,
                                     formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--list', action='store_true', help='print the curated defects and stop')
    parser.add_argument('--curated', action='store_true', help='try the curated defects')
    parser.add_argument('--only', nargs='+', metavar='NAME', help='only these curated defects')
    parser.add_argument('--library', nargs='+', metavar='MODULE', help=f"cosmic-ray over: {', '.join(LIBRARY_TARGETS)}")
    parser.add_argument('--timeout', type=float, default=600.0, help='seconds per test run (default 600)')
    parser.add_argument('--keep', action='store_true', help='keep the scratch copy and print where it is')
    args = parser.parse_args(argv)
    if args.list:
        for d in DEFECTS:
            print(f'{d.name}: {d.what} ({d.path}; caught by {", ".join(Path(t).name for t in d.tests)})')
        return 0
    if not (args.curated or args.only or args.library):
        parser.error('give --list, --curated, --only NAME... or --library MODULE...')
    folder = tempfile.mkdtemp(prefix='heli-mutants-')
    try:
        root = scratch_copy(folder)
        print(f'scratch copy: {root}', flush=True)
        met = True
        if args.curated or args.only:
            met = curated(root, args.only, args.timeout) and met
        if args.library:
            met = library(root, args.library, args.timeout) and met
    finally:
        if args.keep:
            print(f'kept: {folder}')
        else:
            shutil.rmtree(folder, ignore_errors=True)
    return 0 if met else 1


if __name__ == '__main__':
    sys.exit(main())
