"""A git revision's workspace sources beside the working tree's, for benchmarks that compare the two in one
invocation (on a shared machine only such a ratio means anything)."""

import os
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SRC = ROOT / 'ros2_ws' / 'src'


def package_path(src):
    """PYTHONPATH of every package folder under `src` (the layout of any revision of the workspace)."""
    return os.pathsep.join(str(d) for d in sorted(Path(src).iterdir()) if (d / 'package.xml').exists())


def export_sources(revision, folder):
    """ros2_ws/src of `revision` extracted under `folder`; returns that src folder."""
    archive = subprocess.run(['git', '-C', str(ROOT), 'archive', revision, 'ros2_ws/src'], check=True,
                             capture_output=True).stdout
    subprocess.run(['tar', '-x', '-C', str(folder)], input=archive, check=True)
    return Path(folder) / 'ros2_ws' / 'src'


def with_path(pythonpath):
    """The environment with `pythonpath` in front of PYTHONPATH, and the workspace's own packages taken off
    it (but for the generated messages of heli_msgs), so that a revision's sources never mix with the
    installed ones of another layout."""
    env = dict(os.environ)
    workspace = str(ROOT / 'ros2_ws')
    kept = [p for p in env.get('PYTHONPATH', '').split(os.pathsep)
            if p and (not p.startswith(workspace) or 'heli_msgs' in p)]
    env['PYTHONPATH'] = os.pathsep.join([pythonpath, *kept])
    return env


def offline_modules():
    """(scenario module, compiled core module) of the sources on the path: heli_offline's, or heli_bringup's
    in revisions that kept the offline simulation there."""
    import importlib
    for package in ('heli_offline', 'heli_bringup'):
        try:
            return (importlib.import_module(f'{package}.scenario'),
                    importlib.import_module(f'{package}.fast_simulation'))
        except ImportError:
            continue
    raise ImportError('no offline simulation on the path (heli_offline or heli_bringup)')
