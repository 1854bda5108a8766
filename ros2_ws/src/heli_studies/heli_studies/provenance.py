"""Where a study's results come from: the summary's `provenance` entry. No ROS import.

The git revision of the checkout the code runs from and whether its tracked files differ from it (as
`git describe --dirty` counts: untracked files do not), the Python version, the versions of the packages
that shape the numbers (those installed), the engine and the compiled core's version.
"""

import importlib.metadata
import platform
import subprocess
from pathlib import Path

PACKAGES = ('numpy', 'numba', 'scipy', 'pandas', 'dask', 'distributed', 'SALib')


def git_state(folder=None):
    """{'revision': commit hash or None, 'dirty': bool or None} of the checkout holding `folder` (default:
    this module's source)."""
    folder = Path(folder or Path(__file__).resolve().parent)

    def git(*args):
        return subprocess.run(['git', '-C', str(folder), *args], capture_output=True, text=True, timeout=30,
                              check=True).stdout

    try:
        revision = git('rev-parse', 'HEAD').strip()
    except (OSError, subprocess.SubprocessError):
        return {'revision': None, 'dirty': None}
    try:
        dirty = bool(git('status', '--porcelain', '--untracked-files=no').strip())
    except (OSError, subprocess.SubprocessError):
        dirty = None
    return {'revision': revision, 'dirty': dirty}


def package_versions(names=PACKAGES):
    versions = {}
    for name in names:
        try:
            versions[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            continue
    return versions


def provenance(engine_text, core_text, core_version):
    return {'git': git_state(), 'python': platform.python_version(), 'packages': package_versions(),
            'engine': engine_text, 'core': core_text, 'core_version': core_version}
