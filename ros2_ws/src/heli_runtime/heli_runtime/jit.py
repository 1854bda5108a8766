"""numba's `njit`, with its machine-code cache placed where it can be written. No ROS import.

The compiled kernels (heli_sim.compiled_plant, heli_control.laws.rise.compiled) use `cache=True`: numba
keeps the machine code beside the source (`__pycache__`), or, where that folder is not writable, in
its per-user cache folder; when neither is writable it refuses to cache at all (a RuntimeError at
import). Then a per-user folder under the system's temporary directory is used (`choose_cache_dir`).
NUMBA_CACHE_DIR, when set, wins.

numba keys a cached function on the file that defines it (its modification time and size), not on the
files of the compiled functions it inlines. A kernel that inlines functions of other files is defined
after `kernel_cache(its file, those files)`: its cache folder is named after a digest of all their
contents, so an edit of any of them compiles it again instead of loading stale machine code.
"""

import hashlib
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


def sources_digest(files):
    """A short digest of the contents of `files`, in order."""
    digest = hashlib.sha256()
    for path in files:
        with open(path, 'rb') as fh:
            digest.update(fh.read())
        digest.update(b'\0')
    return digest.hexdigest()[:16]


def kernel_cache_dirs(source_file, depends, environ=None):
    """The cache folders, in order of preference, of kernels defined in `source_file` that inline compiled
    functions of `depends`: each is named `<module>-<digest of the sources>`."""
    from pathlib import Path

    from numba.misc.appdirs import AppDirs
    environ = os.environ if environ is None else environ
    source = Path(os.path.realpath(source_file))
    name = f'{source.stem}-{sources_digest([source, *depends])}'
    bases = [environ['NUMBA_CACHE_DIR']] if environ.get('NUMBA_CACHE_DIR') else []
    bases += [source.parent / '__pycache__', AppDirs(appname='numba', appauthor=False).user_cache_dir,
              os.path.join(tempfile.gettempdir(), f'heli-numba-cache-{os.getuid()}')]
    return [os.path.join(base, name) for base in bases]


def kernel_cache(source_file, depends):
    """Cache the `@njit(cache=True)` kernels of `source_file` (call it before they are defined) in the first
    writable folder of `kernel_cache_dirs(source_file, depends)`; returns that folder (None: numba's own)."""
    from numba.core import caching

    class SourcesCacheLocator(caching.InTreeCacheLocator):
        """numba's in-tree locator, in the folder of the registered sources' digest."""

        folders = {}

        def __init__(self, py_func, py_file):
            super().__init__(py_func, py_file)
            self._cache_path = self.folders[os.path.realpath(py_file)]

        @classmethod
        def from_function(cls, py_func, py_file):
            if os.path.realpath(py_file) not in cls.folders:
                return None
            return super().from_function(py_func, py_file)

    locators = caching.CacheImpl._locator_classes
    registered = next((c for c in locators if c.__name__ == 'SourcesCacheLocator'), None)
    if registered is None:
        registered = SourcesCacheLocator
        locators.insert(0, registered)
    folder = next((f for f in kernel_cache_dirs(source_file, depends) if _writable(f)), None)
    if folder is not None:
        registered.folders[os.path.realpath(source_file)] = folder
    return folder
