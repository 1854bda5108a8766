"""One install path: the Docker image runs the project's own set-up, `./heli setup`, and nothing else.

Checked without Docker, from the files themselves:
- docker/Dockerfile is one Debian 12 stage that installs the Debian packages scripts/setup.sh checks for,
  copies the repository and runs `./heli setup`; none of its RUN steps installs Python packages, pins a
  version or builds part of the set-up itself (requirements.lock is the one place versions are set), and
  it runs `./heli run` by default with DDS discovery kept on the host;
- every third-party module the product code imports (every .py of ros2_ws/src/*/ outside the test
  folders, imports inside functions included) is in the standard library, a workspace package, or
  provided by a distribution pinned in requirements.lock (the ROS 2 wheels among them): so the venv the
  set-up builds, on a machine or in the image, can import the product;
- docker/Dockerfile.dockerignore keeps in the build context every file the set-up reads and leaves out
  the local state it recreates (venv, colcon's build/install/log, run outputs).
"""

import ast
import functools
import importlib.metadata
import json
import os
import posixpath
import re
import sys
import xml.etree.ElementTree as ET
from pathlib import Path

ROOT = Path(__file__).resolve().parents[4]
SRC = ROOT / 'ros2_ws' / 'src'
DOCKERFILE = ROOT / 'docker' / 'Dockerfile'
DOCKERIGNORE = ROOT / 'docker' / 'Dockerfile.dockerignore'
LOCK = ROOT / 'requirements.lock'
SETUP_SH = ROOT / 'scripts' / 'setup.sh'

# ---- the Dockerfile ---------------------------------------------------------------------------------

DEBIAN_12 = re.compile(r'debian:(?:12|bookworm)(?:-slim)?(?:@sha256:[0-9a-f]{64})?')
SETUP_CALL = re.compile(r'(?:^|[\s;&|(])\./heli\s+setup(?:$|[\s;&|)])')
# What a RUN step must not do: each is the set-up's business (pip from requirements.lock, the venv, colcon).
FORBIDDEN = {
    'pip': re.compile(r'\bpip[\d.]*\s+install\b|-m\s+pip\b|\b(?:uv|pipx|conda|mamba|easy_install)\b'),
    # name==1.2, name>=1.2 (pip) or name=1.2-3 (apt); option values (--jobs=2) are not pins.
    'pin': re.compile(r'(?<![\w.+-])[A-Za-z0-9][\w.+-]*(?:\s*(?:===|==|~=|>=|<=|!=)\s*|=)v?\d'),
    'own set-up': re.compile(r'\bcolcon\b|-m\s+venv\b|\bvirtualenv\b|\bensurepip\b'),
}


def _instructions(text):
    """[(INSTRUCTION, arguments)] of a Dockerfile: comment lines dropped, continued lines joined."""
    found, pending = [], []
    for line in text.splitlines():
        if line.lstrip().startswith('#') or (not line.strip() and not pending):
            continue
        if line.rstrip().endswith('\\'):
            pending.append(line.rstrip()[:-1].strip())
            continue
        joined = ' '.join([*pending, line.strip()]).strip()
        pending = []
        if joined:
            word, _, args = joined.partition(' ')
            found.append((word.upper(), args.strip()))
    return found


def _command(args):
    """An instruction's command without its leading --options (RUN --mount=..., COPY --chown=...)."""
    if args.startswith('['):
        try:
            return ' '.join(json.loads(args))
        except json.JSONDecodeError:
            pass
    return re.sub(r'^(?:--\S+\s+)*', '', args)


def _apt_packages(text):
    """The packages the RUN steps install with apt-get (or apt) install."""
    runs = ' ; '.join(_command(args) for word, args in _instructions(text) if word == 'RUN')
    return {word for found in re.findall(r'\bapt(?:-get)?\s+install\s+([^;&|]*)', runs)
            for word in found.split() if not word.startswith('-')}


def _dockerfile_findings(text):
    """[(rule, detail)]: what keeps a Dockerfile from running the project's own set-up and nothing else."""
    steps = _instructions(text)
    findings = []
    images = [args.split()[0] for word, args in steps if word == 'FROM']
    if len(images) != 1 or not DEBIAN_12.fullmatch(images[0]):
        findings.append(('base', f'not one Debian 12 stage: FROM {images}'))
    for word, args in steps:
        if word == 'RUN':
            findings += [(rule, f'{match.group(0)!r} in RUN {args}') for rule, pattern in FORBIDDEN.items()
                         if (match := pattern.search(_command(args)))]
    setup = [i for i, (word, args) in enumerate(steps) if word == 'RUN' and SETUP_CALL.search(_command(args))]
    if not setup:
        findings.append(('setup', 'no RUN step calls ./heli setup'))
    copies = [i for i, (word, args) in enumerate(steps)
              if word == 'COPY' and posixpath.normpath((_command(args).split() or [''])[0]) == '.']
    if not copies or (setup and copies[0] > setup[0]):
        findings.append(('copy', 'the repository (COPY . <dir>) is not copied before ./heli setup'))
    if not any(re.search(r'\bROS_AUTOMATIC_DISCOVERY_RANGE[= ]LOCALHOST\b', args)
               for word, args in steps if word == 'ENV'):
        findings.append(('discovery', 'no ENV ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST'))
    last = {word: args for word, args in steps}
    workdir = last.get('WORKDIR', '/')
    try:
        default = json.loads(last.get('ENTRYPOINT', '[]')) + json.loads(last.get('CMD', '[]'))
    except json.JSONDecodeError:
        default = []
    if len(default) != 2 or default[1] != 'run' or \
            posixpath.normpath(posixpath.join(workdir, default[0])) != posixpath.join(workdir, 'heli'):
        findings.append(('default', f'the default command (ENTRYPOINT + CMD, exec form) is not ./heli run: {default}'))
    return findings


BAD_DOCKERFILE = '''FROM ros:jazzy
RUN apt-get update && apt-get install -y python3-numpy=1:1.26.4-1 \\
    # a comment line inside a continued instruction is dropped, the instruction goes on
 && pip3 install --break-system-packages rosbags==0.11.9
COPY ros2_ws/src src
RUN colcon build
ENTRYPOINT ["ros2", "run", "heli_bringup", "heli_run"]
'''


def test_the_dockerfile_checker_flags_an_install_of_its_own():
    rules = [rule for rule, _ in _dockerfile_findings(BAD_DOCKERFILE)]
    assert sorted(rules) == sorted(['base', 'pip', 'pin', 'own set-up', 'setup', 'copy', 'discovery', 'default']), \
        _dockerfile_findings(BAD_DOCKERFILE)
    assert _apt_packages(BAD_DOCKERFILE) == {'python3-numpy=1:1.26.4-1'}
    text = DOCKERFILE.read_text(encoding='utf-8')
    extra = text.replace('RUN ', 'RUN python3.11 -m pip install numba==0.68.1 && ', 1)
    assert sorted(rule for rule, _ in _dockerfile_findings(extra)) == ['pin', 'pip']
    assert [rule for rule, _ in _dockerfile_findings(text.replace('./heli setup', './heli test'))] == ['setup']
    assert [rule for rule, _ in _dockerfile_findings(text.replace('CMD ["run"]', 'CMD ["test"]'))] == ['default']


def test_the_dockerfile_runs_the_projects_set_up_and_nothing_else():
    assert _dockerfile_findings(DOCKERFILE.read_text(encoding='utf-8')) == []


def test_the_dockerfile_installs_what_the_set_up_checks_for():
    # scripts/setup.sh names the Debian packages of every tool it checks for in its messages.
    wanted = {word for hint in re.findall(r'apt-get install -y ([^"\n]+)', SETUP_SH.read_text(encoding='utf-8'))
              for word in hint.split()}
    assert {'python3.11', 'python3.11-venv', 'cmake', 'g++'} <= wanted, wanted
    assert sorted(wanted - _apt_packages(DOCKERFILE.read_text(encoding='utf-8'))) == []


# ---- the product's imports --------------------------------------------------------------------------

# What `python3.11 -m venv` itself installs (ensurepip), before requirements.lock: setup.py needs setuptools.
VENV_BOOTSTRAP = {'pip', 'setuptools'}
# Modules of the genuine ROS 2 tools (scripts/install_ros2_tools.sh: no PyPI wheels, not needed to run the
# product), allowed in launch files only: those are read by `ros2 launch`, which those tools provide.
ROS2_TOOLS = {'launch', 'launch_ros'}


def _norm(name):
    return re.sub(r'[-_.]+', '-', name).lower()


@functools.cache
def _pinned():
    """The normalised names of the distributions requirements.lock pins."""
    text = LOCK.read_text(encoding='utf-8')
    return frozenset(_norm(name) for name in re.findall(r'^([A-Za-z0-9][A-Za-z0-9._-]*)==', text, re.M))


@functools.cache
def _workspace_modules():
    """The workspace's package names (package.xml) and the Python packages they hold."""
    names = set()
    for xml in SRC.glob('*/package.xml'):
        names.add(ET.parse(xml).getroot().findtext('name').strip())
        names.update(init.parent.name for init in xml.parent.glob('*/__init__.py'))
    return frozenset(names)


def _product_files():
    return sorted(path for path in SRC.glob('*/**/*.py')
                  if not {'test', 'tests'} & set(path.relative_to(SRC).parts[:-1]) and path.name != 'conftest.py')


def _imports(path):
    """[(top-level module, line)] of the file's absolute imports, those inside functions too."""
    found = []
    for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'), filename=str(path))):
        if isinstance(node, ast.Import):
            found += [(alias.name.partition('.')[0], node.lineno) for alias in node.names]
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            found.append((node.module.partition('.')[0], node.lineno))
    return found


def _uncovered(files, distributions):
    """'module (file:line): why' for every import no pinned distribution (or the stdlib, the workspace)
    provides; `distributions` maps a top-level module to the installed distributions that provide it."""
    missing = []
    for path in files:
        for module, line in _imports(path):
            if module in sys.stdlib_module_names or module in _workspace_modules() \
                    or (module in ROS2_TOOLS and path.name.endswith('.launch.py')):
                continue
            names = [_norm(d) for d in distributions.get(module, [])]
            # A ROS wheel ros-X also installs the metadata of its Python package X (setup.sh drops the pin X).
            if any(n in _pinned() or f'ros-{n}' in _pinned() or n in VENV_BOOTSTRAP for n in names):
                continue
            shown = path.relative_to(ROOT) if path.is_relative_to(ROOT) else path
            why = f'from {", ".join(names)}, which requirements.lock does not pin' if names \
                else 'no installed distribution provides it (requirements.lock pins none)'
            missing.append(f'{module} ({shown}:{line}): {why}')
    return missing


def test_the_import_checker_catches_an_unpinned_import(tmp_path):
    product = tmp_path / 'probe.py'
    product.write_text('import os\nimport numpy as np\n\n\ndef f():\n    import foo_not_pinned\n'
                       '    from launch import LaunchDescription\n    from heli_runtime import jit\n', encoding='utf-8')
    launch_file = tmp_path / 'probe.launch.py'
    launch_file.write_text('from launch import LaunchDescription\nimport launch_ros.actions\n', encoding='utf-8')
    distributions = {'numpy': ['numpy'], 'foo_not_pinned': ['foo-not-pinned'], 'launch': ['launch']}
    assert _uncovered([product, launch_file], distributions) == [
        f'foo_not_pinned ({product}:6): from foo-not-pinned, which requirements.lock does not pin',
        f'launch ({product}:7): from launch, which requirements.lock does not pin']
    none = 'no installed distribution provides it (requirements.lock pins none)'
    assert _uncovered([product], {}) == [
        f'numpy ({product}:2): {none}', f'foo_not_pinned ({product}:6): {none}', f'launch ({product}:7): {none}']


def test_every_third_party_import_of_the_product_is_pinned():
    # The module -> distribution map is the venv's: the one `./heli setup` builds from requirements.lock.
    assert Path(sys.prefix).resolve() == (ROOT / '.venv').resolve(), \
        f'{sys.prefix}: run this test through ./heli test (the venv of requirements.lock)'
    files = _product_files()
    assert len(files) > 80 and any(path.name.endswith('.launch.py') for path in files), files
    assert {'numpy', 'rclpy', 'heli_msgs', 'setuptools'} <= {m for path in files for m, _ in _imports(path)}
    assert len(_pinned()) > 100 and {'numpy', 'ros-rclpy', 'numba', 'pandas', 'dask', 'salib'} <= _pinned()
    missing = _uncovered(files, importlib.metadata.packages_distributions())
    assert missing == [], 'imports that no pinned distribution provides:\n' + '\n'.join(missing)


# ---- the build context ------------------------------------------------------------------------------

# Local state of a checkout: recreated by the set-up in the image, or not needed there (git history).
LOCAL_STATE = ('.git', '.venv', '.ros2_tools', 'ros2_ws/build', 'ros2_ws/install', 'ros2_ws/log', 'out')
# Caches no set-up reads, wherever they are.
CACHE_DIRS = {'__pycache__', '.pytest_cache', '.ruff_cache'}
SET_UP_SCRIPTS = ('heli', 'scripts/setup.sh', 'scripts/env.sh')
# What the set-up reads, beside what those scripts name themselves; and the tests' configuration, so
# that ./heli test runs in the image too.
NEEDED = (*SET_UP_SCRIPTS, 'requirements.lock', 'ros2_ws/src', 'ros2_ws/cmake', 'pytest.ini', 'conftest.py',
          'ruff.toml')
# The scripts' variables for the repository root and the workspace.
SCRIPT_ROOTS = {'ROOT': '', 'root': '', '_heli_root': '', 'WS': 'ros2_ws/', '_heli_ws': 'ros2_ws/'}


def _pattern_regex(pattern):
    """A dockerignore pattern as a regular expression: Go's filepath.Match with `**` for any folders."""
    out, i = '', 0
    while i < len(pattern):
        ch = pattern[i]
        if pattern.startswith('**', i):
            i += 2 + pattern.startswith('/', i + 2)
            out += '.*' if i >= len(pattern) else '(?:.*/)?'
            continue
        if ch == '*':
            out += '[^/]*'
        elif ch == '?':
            out += '[^/]'
        elif ch == '[' and ']' in pattern[i + 1:]:
            end = pattern.index(']', i + 1)
            out += '[' + pattern[i + 1:end].replace('\\', '\\\\') + ']'
            i = end
        elif ch == '\\' and i + 1 < len(pattern):
            i += 1
            out += re.escape(pattern[i])
        else:
            out += re.escape(ch)
        i += 1
    return re.compile(out)


def _ignore_rules(text):
    """[(is an exception (!), regex)] of a .dockerignore, in order (comments are lines starting with #)."""
    rules = []
    for line in text.splitlines():
        line = '' if line.startswith('#') else line.strip()
        if line:
            exception = line.startswith('!')
            pattern = posixpath.normpath(line[1:].strip() if exception else line).lstrip('/')
            rules.append((exception, _pattern_regex(pattern)))
    return rules


def _excluded(rules, path):
    """Whether the context leaves out `path`: the last rule matching it or one of its parent folders decides."""
    parts = path.split('/')
    candidates = [path] + ['/'.join(parts[:n]) for n in range(1, len(parts))]
    excluded = False
    for exception, regex in rules:
        if any(regex.fullmatch(candidate) for candidate in candidates):
            excluded = not exception
    return excluded


def _under(path, folders):
    return any(path == folder or path.startswith(folder + '/') for folder in folders)


def _referenced_paths(text):
    """Repository paths a shell script names through its root variables ("$ROOT/x", "$WS/src", ...), cut
    before the first component holding a variable or a wildcard."""
    found = set()
    for var, rest in re.findall(r'\$\{?(' + '|'.join(SCRIPT_ROOTS) + r')\}?"?/([^\s"\';|&)\]},]*)', text):
        parts = []
        for part in (SCRIPT_ROOTS[var] + rest).split('/'):
            if not part or any(c in part for c in '$*?[<{'):
                break
            parts.append(part)
        if parts:
            found.add('/'.join(parts))
    return found


def _files(path):
    """The files of a repository path (itself when a file), local state and caches left out."""
    if (ROOT / path).is_file():
        return [path]
    found = []
    for folder, subfolders, names in os.walk(ROOT / path):
        here = Path(folder).relative_to(ROOT).as_posix()
        subfolders[:] = [s for s in subfolders if not _under(f'{here}/{s}', LOCAL_STATE)
                         and s not in CACHE_DIRS and not s.endswith('.egg-info')]
        found += [f'{here}/{name}' for name in names if not name.endswith('.pyc')]
    return found


def test_the_ignore_matcher_follows_dockerignore_rules():
    rules = _ignore_rules('# comment\n*\n!requirements.lock\n!ros2_ws/src\n**/__pycache__\n/out/\n')
    assert not _excluded(rules, 'requirements.lock') and not _excluded(rules, 'ros2_ws/src/a/b.py')
    assert _excluded(rules, 'heli') and _excluded(rules, 'ros2_ws/cmake/x.cmake')
    assert _excluded(rules, 'ros2_ws/src/a/__pycache__/b.pyc')
    rules = _ignore_rules('out\n*.log\nros2_ws/b?ild\n**/*.egg-info\n[.]venv\n')
    assert _excluded(rules, 'out/x') and not _excluded(rules, 'docs/out/x')
    assert _excluded(rules, 'a.log') and not _excluded(rules, 'docs/a.log')
    assert _excluded(rules, 'ros2_ws/build/x') and not _excluded(rules, 'ros2_ws/src/build')
    assert _excluded(rules, 'a/b/c.egg-info/PKG-INFO') and _excluded(rules, '.venv/bin/python')
    assert _referenced_paths('A="$ROOT/requirements.lock"; cd "$WS" && find src; "$root"/bench/*.py '
                             '$WS/log/latest_build/<p>/x "${ROOT}/scripts/env.sh" [$WS/src]') == {
        'requirements.lock', 'bench', 'ros2_ws/log/latest_build', 'scripts/env.sh', 'ros2_ws/src'}


def test_the_build_context_keeps_what_the_set_up_needs():
    rules = _ignore_rules(DOCKERIGNORE.read_text(encoding='utf-8'))
    named = set().union(*(_referenced_paths((ROOT / s).read_text(encoding='utf-8')) for s in SET_UP_SCRIPTS))
    assert {'requirements.lock', 'scripts/setup.sh', 'ros2_ws/src', '.venv'} <= named, sorted(named)
    needed = sorted(set(NEEDED) | {path for path in named if not _under(path, LOCAL_STATE)})
    assert [path for path in needed if not (ROOT / path).exists()] == [], 'named by the set-up, not in the checkout'
    files = sorted({file for path in needed for file in _files(path)})
    assert len(files) > 100 and 'ros2_ws/cmake/drop_missing_include_dirs.cmake' in files
    left_out = [file for file in files if _excluded(rules, file)]
    assert left_out == [], f'{DOCKERIGNORE.name} leaves out what the set-up needs: {left_out}'
    assert [path for path in LOCAL_STATE if not (_excluded(rules, path) and _excluded(rules, f'{path}/x'))] == []
    assert _excluded(rules, 'ros2_ws/src/heli_sim/heli_sim/__pycache__/plant.cpython-311.pyc')
