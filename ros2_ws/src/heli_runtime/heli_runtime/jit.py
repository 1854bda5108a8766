"""numba's `njit`, with its machine-code cache placed where it can be written. No ROS import.

The compiled kernels (heli_sim.compiled_plant, heli_control.compiled_rise) use `cache=True`: numba
keeps the machine code beside the source (`__pycache__`), or, where that folder is not writable, in
its per-user cache folder; when neither is writable it refuses to cache at all (a RuntimeError at
import). Then a per-user folder under the system's temporary directory is used (`choose_cache_dir`).
NUMBA_CACHE_DIR, when set, wins.
"""

import os
import tempfile


def _writable(folder):
    """True when `folder` exists or can be created and a file can be written in it."""
    try:
        os.makedirs(folder, exist_ok=True)
        tempfile.TemporaryFile(dir=folder).close()
        return True
    except OSError:
        return False


def choose_cache_dir(source_dir, user_cache_dir, environ):
    """The NUMBA_CACHE_DIR a module in `source_dir` needs, or None when numba's own choice works."""
    if environ.get('NUMBA_CACHE_DIR'):
        return None
    if _writable(os.path.join(source_dir, '__pycache__')) or _writable(user_cache_dir):
        return None
    return os.path.join(tempfile.gettempdir(), f'heli-numba-cache-{os.getuid()}')


def numba_for(source_file):
    """The numba module, its cache folder set (if needed) for kernels defined in `source_file`."""
    from pathlib import Path

    import numba
    from numba.misc.appdirs import AppDirs
    folder = choose_cache_dir(str(Path(source_file).resolve().parent),
                              AppDirs(appname='numba', appauthor=False).user_cache_dir, os.environ)
    if folder is not None:
        os.makedirs(folder, exist_ok=True)
        numba.config.CACHE_DIR = folder
    return numba
