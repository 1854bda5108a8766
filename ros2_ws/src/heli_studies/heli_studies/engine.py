"""Engines that map a function over a study's tasks: serial (in this process) or Dask distributed.
No ROS import.

Dask: by default a LocalCluster of worker processes, one per core, one thread each (the simulation is
compute-bound Python/numba); with `scheduler=ADDRESS` the client joins an existing cluster
(`dask scheduler` and `dask worker` started elsewhere). Results come back in task order whatever the
worker that computed them; a worker lost mid-study (killed, crashed) makes the scheduler rerun its
tasks on another worker, and its nanny restarts it. `Engine.map` reports completed units to a callback,
which drives the progress bar.
"""

import os
import sys

from heli_runtime.config_schema import ConfigError

ENGINES = ('dask', 'serial')


class SerialEngine:
    name = 'serial'
    workers = 1

    def map(self, fn, items, sizes=None, on_done=None):
        results = []
        for i, item in enumerate(items):
            results.append(fn(item))
            if on_done is not None:
                on_done(1 if sizes is None else sizes[i])
        return results

    def close(self):
        pass

    def describe(self):
        return 'serial (this process)'


class DaskEngine:
    name = 'dask'

    def __init__(self, workers=None, scheduler=None, connect_timeout=5.0):
        # Imported here: a serial study does not pay for dask's import.
        from distributed import Client, LocalCluster

        self.scheduler = scheduler
        self.cluster = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=connect_timeout)
            except (OSError, TimeoutError, ValueError) as exc:
                raise ConfigError(f'--scheduler {scheduler!r}: no Dask scheduler reachable there '
                                  f'({type(exc).__name__}: {exc})') from None
        else:
            n = workers or os.cpu_count() or 1
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                        dashboard_address=None, host='127.0.0.1', silence_logs=40)
            self.client = Client(self.cluster)
        self.workers = max(1, len(self.client.scheduler_info(n_workers=-1).get('workers', {})))

    def map(self, fn, items, sizes=None, on_done=None):
        from distributed import as_completed

        futures = self.client.map(fn, items, pure=False)
        position = {f.key: i for i, f in enumerate(futures)}
        results = [None] * len(futures)
        for future in as_completed(futures):
            i = position[future.key]
            results[i] = future.result()
            if on_done is not None:
                on_done(1 if sizes is None else sizes[i])
        return results

    def worker_pids(self):
        """{worker address: process id} (tests kill one mid-study)."""
        return self.client.run(os.getpid)

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def describe(self):
        where = f'scheduler {self.scheduler}' if self.scheduler else 'LocalCluster'
        return f'dask distributed, {where}, {self.workers} worker(s)'


def make_engine(engine='dask', workers=None, scheduler=None):
    if engine not in ENGINES:
        raise ConfigError(f"engine: expected one of {', '.join(ENGINES)}, got {engine!r}")
    if workers is not None and (isinstance(workers, bool) or not isinstance(workers, int) or workers < 1):
        raise ConfigError(f'workers: expected an integer >= 1, got {workers!r}')
    if engine == 'serial':
        if scheduler:
            raise ConfigError(f'--scheduler {scheduler!r}: only with the dask engine')
        return SerialEngine()
    return DaskEngine(workers=workers, scheduler=scheduler)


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
