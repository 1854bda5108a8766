"""Dask worker plugins of the study engine (imported by the dask engine only: it imports distributed).
No ROS import."""

import logging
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


class SchedulerGoneFilter(logging.Filter):
    """Drops the worker's error that its heartbeat could not reach the scheduler. A LocalCluster's scheduler
    runs in the study's own process, so the only way it goes is that process closing the cluster (at the
    end, or after a Ctrl-C); a heartbeat in flight then logs that error with its traceback on the
    terminal, where the study prints one line."""

    MESSAGE = 'Failed to communicate with scheduler during heartbeat'

    def filter(self, record):
        return not str(record.msg).startswith(self.MESSAGE)


class QuietLocalSchedulerLoss(WorkerPlugin):
    """Installs SchedulerGoneFilter on the worker's logger (LocalCluster workers only: with a scheduler of
    its own elsewhere, losing it is news)."""

    name = 'heli-quiet-local-scheduler-loss'
    idempotent = True

    def setup(self, worker):
        logger = logging.getLogger('distributed.worker')
        if not any(isinstance(f, SchedulerGoneFilter) for f in logger.filters):
            logger.addFilter(SchedulerGoneFilter())
