"""heli_runtime.jit: the cache folder of a kernel follows the contents of the sources it is compiled from."""

import os

from heli_runtime.jit import kernel_cache_dirs, sources_digest


def test_the_cache_folder_changes_with_any_source_and_only_with_its_contents(tmp_path):
    kernel, law = tmp_path / 'kernel.py', tmp_path / 'law.py'
    kernel.write_text('def kernel(): pass\n')
    law.write_text('def law(): return 1.0\n')
    first = kernel_cache_dirs(kernel, [law], environ={})
    assert first[0] == os.path.join(tmp_path, '__pycache__', f'kernel-{sources_digest([kernel, law])}')
    os.utime(law, (1, 1))                      # a new time, the same contents: the same folders
    assert kernel_cache_dirs(kernel, [law], environ={}) == first
    law.write_text('def law(): return 2.0\n')   # an edit of the inlined file: other folders
    second = kernel_cache_dirs(kernel, [law], environ={})
    assert all(a != b for a, b in zip(first, second))
    assert len(sources_digest([kernel, law])) == 16


def test_numba_cache_dir_in_the_environment_comes_first(tmp_path):
    kernel = tmp_path / 'kernel.py'
    kernel.write_text('x = 1\n')
    folders = kernel_cache_dirs(kernel, [], environ={'NUMBA_CACHE_DIR': str(tmp_path / 'cache')})
    assert folders[0] == os.path.join(tmp_path, 'cache', f'kernel-{sources_digest([kernel])}')
