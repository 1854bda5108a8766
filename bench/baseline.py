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
    """The environment with `pythonpath` in front of PYTHONPATH."""
    env = dict(os.environ)
    env['PYTHONPATH'] = pythonpath + os.pathsep + env.get('PYTHONPATH', '')
    return env
