"""Engines that map a function over a study's tasks: serial (in this process) or Dask distributed.
No ROS import.

Dask: by default a LocalCluster of worker processes, one per core, one thread each (the simulation is
compute-bound Python/numba); with `scheduler=ADDRESS` the client joins an existing cluster
(`dask scheduler` and `dask worker` started elsewhere). Results come back in task order whatever the
worker that computed them; a worker lost mid-study (killed, crashed) makes the scheduler rerun its
tasks on another worker, and its nanny restarts it. `Engine.map` hands each task's result to a callback
as it completes (the study keeps it on disk at once) and reports completed units to another, which
drives the progress bar.

The worker processes of a LocalCluster ignore SIGINT: a Ctrl-C at the terminal reaches the whole process
group, and it is the study (this process) that stops, keeps what is done and closes the cluster.
`dashboard=True` serves Dask's dashboard on 127.0.0.1 (port 8787, or a free one when that is taken).
"""

import importlib.util
import os
import signal
import sys
import threading
from contextlib import contextmanager

from heli_runtime.config_schema import ConfigError

ENGINES = ('dask', 'serial')


class SerialEngine:
    name = 'serial'
    workers = 1

    def map(self, fn, items, sizes=None, on_done=None, on_result=None):
        """[fn(item) for item in items]; `on_result(i, result)` as task i completes, then
        `on_done(sizes[i])` (1 per task without sizes)."""
        results = []
        for i, item in enumerate(items):
            results.append(fn(item))
            if on_result is not None:
                on_result(i, results[-1])
            if on_done is not None:
                on_done(1 if sizes is None else sizes[i])
        return results

    def close(self):
        pass

    def describe(self):
        return 'serial (this process)'


class DaskEngine:
    name = 'dask'

    def __init__(self, workers=None, scheduler=None, connect_timeout=5.0, dashboard=False):
        # Imported here: a serial study does not pay for dask's import.
        from distributed import Client, LocalCluster

        self.scheduler = scheduler
        self.cluster = self.client = None
        # A Ctrl-C while the engine starts takes effect once it is up (and then closes it): one inside the
        # start would leave a half-made cluster behind. While the LocalCluster itself starts, SIGINT is
        # ignored (a Ctrl-C then is lost), so that the workers started then inherit that; the plugin
        # covers the workers a nanny restarts later.
        try:
            with _sigint_deferred():
                if scheduler:
                    try:
                        self.client = Client(scheduler, timeout=connect_timeout)
                    except (OSError, TimeoutError, ValueError) as exc:
                        raise ConfigError(f'--scheduler {scheduler!r}: no Dask scheduler reachable there '
                                          f'({type(exc).__name__}: {exc})') from None
                else:
                    n = workers or os.cpu_count() or 1
                    with _sigint_ignored():
                        self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                                    dashboard_address='127.0.0.1:8787' if dashboard else None,
                                                    host='127.0.0.1', silence_logs=40)
                    self.client = Client(self.cluster)
                    from heli_studies.worker_plugins import IgnoreSigint, QuietLocalSchedulerLoss
                    self.client.register_plugin(IgnoreSigint())
                    self.client.register_plugin(QuietLocalSchedulerLoss())
                self.dashboard_url = _dashboard_link(self.client) if dashboard else None
                self.workers = max(1, len(self.client.scheduler_info(n_workers=-1).get('workers', {})))
        except BaseException:
            self.close()
            raise

    def map(self, fn, items, sizes=None, on_done=None, on_result=None):
        """As SerialEngine.map; the callbacks run in this process, in completion order."""
        from distributed import as_completed

        # A KeyboardInterrupt inside a call that waits on the client's event loop (map, result) makes
        # distributed log an error of its own: there a Ctrl-C takes effect when the call returns. The
        # wait for the next completed task is a plain condition, which an interrupt leaves cleanly.
        with _sigint_deferred():
            futures = self.client.map(fn, items, pure=False)
        position = {f.key: i for i, f in enumerate(futures)}
        results = [None] * len(futures)
        try:
            for future in as_completed(futures):
                i = position[future.key]
                with _sigint_deferred():
                    results[i] = future.result()
                if on_result is not None:
                    on_result(i, results[i])
                if on_done is not None:
                    on_done(1 if sizes is None else sizes[i])
        except BaseException:
            # Interrupted (Ctrl-C) or failed: the tasks still queued are of no use any more.
            with _sigint_deferred():
                self.client.cancel(futures)
            raise
        return results

    def worker_pids(self):
        """{worker address: process id} (tests kill one mid-study)."""
        return self.client.run(os.getpid)

    def close(self):
        # Not cut short by a Ctrl-C (that one takes effect after): a half-closed cluster hangs the exit.
        with _sigint_deferred():
            if self.client is not None:
                self.client.close()
            if self.cluster is not None:
                self.cluster.close()
            self.client = self.cluster = None

    def describe(self):
        where = f'scheduler {self.scheduler}' if self.scheduler else 'LocalCluster'
        return f'dask distributed, {where}, {self.workers} worker(s)'


class _sigint_ignored:
    """SIGINT ignored within the block (child processes started there inherit it); a no-op off the main
    thread, where the disposition cannot be changed."""

    def __enter__(self):
        self.old = None
        if threading.current_thread() is threading.main_thread():
            self.old = signal.signal(signal.SIGINT, signal.SIG_IGN)
        return self

    def __exit__(self, *exc):
        if self.old is not None:
            signal.signal(signal.SIGINT, self.old)
        return False


def _dashboard_link(client):
    """The address of the scheduler's dashboard; None when it serves none (`dask scheduler --no-dashboard`)."""
    try:
        return client.dashboard_link
    except (KeyError, TypeError):
        return None


@contextmanager
def _sigint_deferred():
    """A SIGINT within the block is handed to the SIGINT handler in force once the block ends (main
    thread only; elsewhere Python delivers no signal anyway)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    pending = []
    previous = signal.signal(signal.SIGINT, lambda signum, frame: pending.append(signum))
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, previous)
        if pending:
            if callable(previous):
                previous(signal.SIGINT, None)
            elif previous == signal.SIG_DFL:
                raise KeyboardInterrupt


def check_dashboard_support(engine, scheduler):
    """Refuse --dashboard where there is no dashboard to start; None or a note on what it lacks."""
    if engine == 'serial':
        raise ConfigError('--dashboard: only with the dask engine')
    if scheduler:
        return None
    if importlib.util.find_spec('bokeh') is None:
        return 'its live plots need bokeh >= 3.1, not installed here; the workers meanwhile'

    return None


def make_engine(engine='dask', workers=None, scheduler=None, dashboard=False):
    if engine not in ENGINES:
        raise ConfigError(f"engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f'workers: expected an integer >= 1, got {workers!r}')
    if engine == 'serial':
        if scheduler:
            raise ConfigError(f'--scheduler {scheduler!r}: only with the dask engine')
        if dashboard:
            raise ConfigError('--dashboard: only with the dask engine')
        return SerialEngine()
    return DaskEngine(workers=workers, scheduler=scheduler, dashboard=dashboard)


class Progress:
    """A tqdm bar with the ETA on a terminal (stderr); silent otherwise, unless forced."""

    def __init__(self, total, label, enabled=None):
        from tqdm import tqdm

        enabled = sys.stderr.isatty() if enabled is None else enabled
        self.bar = tqdm(total=total, desc=label, unit='run', disable=not enabled, smoothing=0.1,
                        dynamic_ncols=True)

    def __call__(self, n):
        self.bar.update(n)

    def close(self):
        self.bar.close()
