"""Dask worker plugins of the study engine (imported by the dask engine only: it imports distributed).
No ROS import."""

import signal
import threading

from distributed.diagnostics.plugin import WorkerPlugin


class IgnoreSigint(WorkerPlugin):
    """The worker process ignores SIGINT: a Ctrl-C at the terminal, which reaches every process of its
    group, stops the study in the client process, not the workers under it (engine.py)."""

    name = 'heli-ignore-sigint'
    idempotent = True

    def setup(self, worker):
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
