"""The shipped configuration files, the launch file, the installed executables and the package manifests.

- config/stack_<timing>.yaml equal stack_parameters(load_scenario('paper'), timing, ...) exactly;
- the launch file parses and names only installed executables;
- every console_script of every setup.py is installed as ros2_ws/install/<pkg>/lib/<pkg>/<exe>;
- package.xml files are format 3 with a description, a maintainer and a license;
- a node started with a bad parameter fails with one clear line, a non-zero status and no traceback.
"""

import ast
import os
import subprocess
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
import yaml

from heli_offline.scenario import load_scenario

from heli_bringup.launcher import EXECUTABLES
from heli_bringup.stack_parameters import NODE_NAMES, as_ros_parameter_file, parameter_file_key, stack_parameters

WS = Path(__file__).resolve().parents[3]          # ros2_ws
SRC = WS / 'src'
INSTALL = WS / 'install'
BRINGUP = SRC / 'heli_bringup'
PACKAGES = sorted(p.parent.name for p in SRC.glob('*/package.xml'))


def _installed(package, executable):
    return INSTALL / package / 'lib' / package / executable


# ----- stack parameter files -----

@pytest.mark.parametrize('timing,duration', [('realtime', 0.0), ('lockstep', None)])
def test_stack_parameter_file_equals_the_paper_scenario(timing, duration):
    path = BRINGUP / 'config' / f'stack_{timing}.yaml'
    on_disk = yaml.safe_load(path.read_text())
    expected = as_ros_parameter_file(stack_parameters(load_scenario('paper'), timing, duration))
    assert on_disk == expected, f'{path.name} differs from stack_parameters(paper, {timing!r}): regenerate it ' \
                                'with python -m heli_bringup.generate_parameters'
    # Keyed /**/<node>: the file applies to the stack under any namespace (docs/vehicles.md).
    assert list(on_disk) == [parameter_file_key(node) for node in NODE_NAMES] == [f'/**/{n}' for n in NODE_NAMES]
    # Every value's type is what the node declares (a YAML 1 where 1.0 is meant would be refused).
    plant = on_disk['/**/plant_simulator']['ros__parameters']
    assert isinstance(plant['physics_rate'], float) and isinstance(plant['duration'], float)
    assert all(isinstance(v, float) for v in plant['disturbance_coefficients'])


def test_stack_parameter_files_are_what_the_module_prints(capsys):
    from heli_bringup.stack_parameters import main
    for timing in ('realtime', 'lockstep'):
        main(['paper', timing])
        printed = yaml.safe_load(capsys.readouterr().out)
        assert printed == yaml.safe_load((BRINGUP / 'config' / f'stack_{timing}.yaml').read_text())


def test_installed_parameter_files_are_the_sources():
    share = INSTALL / 'heli_bringup' / 'share' / 'heli_bringup' / 'config'
    for timing in ('realtime', 'lockstep'):
        installed = share / f'stack_{timing}.yaml'
        assert installed.exists(), f'{installed} not installed'
        assert installed.read_text() == (BRINGUP / 'config' / f'stack_{timing}.yaml').read_text()


# ----- launch file -----

def _launch_nodes(tree):
    """(package, executable) pairs the launch file names: the literal tuples it iterates over for Node()."""
    pairs = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Tuple) and len(node.elts) == 2 and all(
                isinstance(e, ast.Constant) and isinstance(e.value, str) for e in node.elts):
            pkg, exe = (e.value for e in node.elts)
            if pkg in PACKAGES:
                pairs.append((pkg, exe))
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'Node':
            kw = {k.arg: k.value for k in node.keywords}
            if isinstance(kw.get('package'), ast.Constant) and isinstance(kw.get('executable'), ast.Constant):
                pairs.append((kw['package'].value, kw['executable'].value))
    return pairs


def test_launch_file_parses_and_names_installed_executables():
    path = BRINGUP / 'launch' / 'heli_stack.launch.py'
    tree = ast.parse(path.read_text(), filename=str(path))
    functions = {n.name for n in tree.body if isinstance(n, ast.FunctionDef)}
    assert 'generate_launch_description' in functions
    pairs = _launch_nodes(tree)
    # The four nodes, and the observers record:=true and live:=true start beside them.
    assert sorted(pairs) == sorted([(pkg, exe) for pkg, exe, _ in EXECUTABLES]
                                   + [('heli_bags', 'heli_record'), ('heli_viz', 'heli_foxglove')]), pairs
    for pkg, exe in pairs:
        assert os.access(_installed(pkg, exe), os.X_OK), f'launch file names {pkg}/{exe}: not installed'
    assert (INSTALL / 'heli_bringup' / 'share' / 'heli_bringup' / 'launch' / path.name).exists()


def test_launch_file_defaults_name_existing_parameter_files():
    text = (BRINGUP / 'launch' / 'heli_stack.launch.py').read_text()
    tree = ast.parse(text)
    choices = None
    for node in ast.walk(tree):
        if isinstance(node, ast.Call) and getattr(node.func, 'id', None) == 'DeclareLaunchArgument':
            kw = {k.arg: k.value for k in node.keywords}
            if node.args and getattr(node.args[0], 'value', None) == 'timing':
                choices = ast.literal_eval(kw['choices'])
    assert choices == ['realtime', 'lockstep']
    for timing in choices:     # the default params_file is config/stack_<timing>.yaml
        assert (BRINGUP / 'config' / f'stack_{timing}.yaml').exists()


# ----- executables -----

def _console_scripts(setup_py):
    tree = ast.parse(setup_py.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.keyword) and node.arg == 'entry_points':
            entry_points = ast.literal_eval(node.value)
            return [line.split('=')[0].strip() for line in entry_points.get('console_scripts', [])]
    return []


def test_every_console_script_is_installed():
    found = {}
    for setup_py in sorted(SRC.glob('*/setup.py')):
        package = setup_py.parent.name
        scripts = _console_scripts(setup_py)
        for exe in scripts:
            path = _installed(package, exe)
            assert path.exists() and os.access(path, os.X_OK), f'{package}/{exe} not installed at {path}'
        found[package] = scripts
    assert {'plant_simulator', 'sensor_noise'} <= set(found['heli_sim'])
    assert {'reference_generator', 'rise_controller'} <= set(found['heli_control'])
    assert {'heli_run', 'heli_launch'} <= set(found['heli_bringup'])
    assert found['heli_offline'] == ['heli_offline']
    assert {'heli_record', 'heli_replay', 'heli_regression', 'heli_report', 'heli_review'} == set(found['heli_bags'])
    assert found['heli_runtime'] == found['heli_testing'] == []


# ----- package manifests -----

@pytest.mark.parametrize('package', PACKAGES)
def test_package_xml_is_format_3_and_complete(package):
    root = ET.parse(SRC / package / 'package.xml').getroot()
    assert root.tag == 'package' and root.get('format') == '3'
    assert root.findtext('name') == package
    assert (root.findtext('version') or '').count('.') == 2
    assert len((root.findtext('description') or '').strip()) > 10
    maintainer = root.find('maintainer')
    assert maintainer is not None and maintainer.text.strip() and '@' in maintainer.get('email', '')
    assert (root.findtext('license') or '').strip()
    assert root.find('export/build_type') is not None


# ----- a bad parameter at start-up -----

BAD_STARTS = [
    ('heli_control', 'rise_controller', 'rate:=-5.0', 'rate'),
    ('heli_control', 'rise_controller', 'alpha:=[0.4, 1.0, 1.0]', 'alpha[0]'),
    ('heli_control', 'reference_generator', 'rate:=-5.0', 'rate'),
    ('heli_sim', 'plant_simulator', 'physics_rate:=-5.0', 'physics_rate'),
    ('heli_sim', 'plant_simulator', 'physics_rate:=abc', 'physics_rate'),
    ('heli_sim', 'sensor_noise', 'seed:=-1', 'seed'),
]


@pytest.mark.parametrize('package,executable,assignment,named', BAD_STARTS,
                         ids=[f'{e}-{a.split(":=")[0]}-{a.split(":=")[1]}' for _, e, a, _ in BAD_STARTS])
def test_bad_start_up_parameter_fails_cleanly(ros_domain_id, package, executable, assignment, named):
    proc = subprocess.run([str(_installed(package, executable)), '--ros-args', '-p', assignment],
                          capture_output=True, text=True, timeout=30, env=dict(os.environ))
    output = proc.stdout + proc.stderr
    assert proc.returncode != 0, f'{executable} accepted {assignment}: {output}'
    assert 'Traceback' not in output, output
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert lines, 'no message'
    assert lines[-1].startswith(f'{executable}: ') and named in lines[-1], lines[-1]
    value = assignment.split(':=')[1]
    assert value.strip('[]').split(',')[0] in lines[-1], lines[-1]


def test_heli_launch_options_reach_every_node_parameter():
    """heli_launch's stack-wide options land in every node's parameters, checked against the declarations."""
    import argparse

    from heli_offline.scenario import load_scenario

    from heli_bringup.launcher import add_realtime_options, with_realtime_settings
    from heli_bringup.stack_parameters import stack_parameters
    parser = argparse.ArgumentParser()
    add_realtime_options(parser)
    args = parser.parse_args(['--stream-reliability', 'best_effort', '--rt-priority', '40'])
    parameters = with_realtime_settings(stack_parameters(load_scenario('paper'), 'realtime', 0.0), args)
    assert {(node, p['stream_reliability'], p['rt_priority']) for node, p in parameters.items()} == {
        (node, 'best_effort', 40) for node in ('plant_simulator', 'sensor_noise', 'reference_generator',
                                               'rise_controller')}
    args.rt_priority = 100
    with pytest.raises(ValueError, match='rt_priority'):
        with_realtime_settings(stack_parameters(load_scenario('paper'), 'realtime', 0.0), args)


def test_heli_launch_adds_its_key_and_the_given_options_after_a_parameter_file(tmp_path):
    """heli_launch --params-file FILE (launcher.file_overrides): the file's values stand; after it, every node
    that signs or verifies gets the launch's fresh key (mode 0600) unless the file names one or opts out,
    and every node the real-time options given, checked against the declarations; nothing else."""
    import argparse
    import stat

    import yaml

    from heli_offline.scenario import load_scenario

    from heli_bringup.launcher import add_realtime_options, file_overrides, write_parameter_file
    from heli_bringup.stack_parameters import KEY_HOLDERS, READERS, stack_parameters
    parser = argparse.ArgumentParser()
    add_realtime_options(parser)
    parser.add_argument('--command-auth', choices=('on', 'off'))
    parser.add_argument('--command-key-file')
    (tmp_path / 'file').mkdir()
    (tmp_path / 'launch').mkdir()
    given = write_parameter_file(stack_parameters(load_scenario('paper'), 'realtime', 0.0), tmp_path / 'file')

    plain = file_overrides(given, parser.parse_args([]), tmp_path / 'launch')
    key = tmp_path / 'launch' / 'command.key'
    assert plain == {node: ['-p', f'command_key_file:={key}'] for node in KEY_HOLDERS}
    assert stat.S_IMODE(key.stat().st_mode) == 0o600 and len(key.read_bytes()) == 32

    realtime = file_overrides(given, parser.parse_args(['--rt-priority', '40', '--gc-mode', 'freeze',
                                                        '--command-key-file', '/k']), tmp_path)
    assert set(realtime) == {'plant_simulator', 'sensor_noise', 'reference_generator', 'rise_controller'}
    for node, arguments in realtime.items():
        assert arguments == (['-p', 'command_key_file:=/k'] if node in KEY_HOLDERS else []) + [
            '-p', 'rt_priority:=40', '-p', 'gc_mode:=freeze'], (node, arguments)

    off = file_overrides(given, parser.parse_args(['--command-auth', 'off']), tmp_path)
    assert off == {node: ['-p', 'command_auth:=off'] for node in READERS}
    keyed = yaml.safe_load(given.read_text())
    keyed['/**/plant_simulator']['ros__parameters']['command_key_file'] = '/file/key'
    (tmp_path / 'keyed.yaml').write_text(yaml.safe_dump(keyed))
    assert file_overrides(tmp_path / 'keyed.yaml', parser.parse_args([]), tmp_path) == {}
    with pytest.raises(ValueError, match="rt_priority"):
        file_overrides(given, parser.parse_args(['--rt-priority', '100']), tmp_path)


@pytest.mark.parametrize('package,executable,name', EXECUTABLES, ids=[e[1] for e in EXECUTABLES])
def test_a_bad_stall_delay_in_the_environment_exits_with_one_line(package, executable, name):
    """HELI_STALL_DUMP_S (heli_runtime.node_main.stall_dump_s) that is not a number of seconds > 0: every node
    exits with status 2 and one line naming the variable and the value, before it starts ROS."""
    done = subprocess.run([str(_installed(package, executable))], env={**os.environ, 'HELI_STALL_DUMP_S': 'soon'},
                          capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == f"{name}: HELI_STALL_DUMP_S: expected a number of seconds > 0, got 'soon'"


@pytest.mark.parametrize('timing', ['lockstep', 'realtime'])
def test_the_plant_refuses_a_shipped_parameter_file_without_a_key_in_one_line(timing):
    """The shipped parameter files name no key (a key is per run): the plant started on one alone, with
    command authentication on by default, exits with status 2 and one line saying how to fix it."""
    argv = [str(_installed('heli_sim', 'plant_simulator')), '--ros-args', '--params-file',
            str(BRINGUP / 'config' / f'stack_{timing}.yaml')]
    done = subprocess.run(argv, capture_output=True, text=True, timeout=120)
    assert done.returncode == 2, done.stderr
    assert done.stderr.strip() == (
        'plant_simulator: parameter command_key_file: empty while command_auth is on (servo commands must be '
        'authenticated): give the key the controller signs with (-p command_key_file:=PATH; ./heli keygen PATH '
        'makes one), or opt out with -p command_auth:=off')
