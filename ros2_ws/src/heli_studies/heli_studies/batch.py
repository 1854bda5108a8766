"""A batch of planned runs on an engine: chunked into tasks, computed, returned in plan order. No ROS import."""

import math

from heli_studies import runner


def chunked(plans, chunk):
    return [plans[i:i + chunk] for i in range(0, len(plans), chunk)]


def default_chunk(n_runs, workers):
    """About eight tasks per worker (load balance, and a lost worker costs little), at most 50 runs each."""
    return max(1, min(50, math.ceil(n_runs / (8 * max(1, workers)))))


def execute(study, plans, engine, progress=None):
    """Rows of `plans` on `engine`, in plan order."""
    chunk = study.chunk or default_chunk(len(plans), engine.workers)
    tasks = chunked(plans, chunk)
    base, limit = study.base_data, study.success_rms_deg
    results = engine.map(_ChunkTask(base, limit), tasks, sizes=[len(t) for t in tasks], on_done=progress)
    return [row for rows in results for row in rows]


class _ChunkTask:
    """A picklable callable: the rows of one chunk of runs (shipped to the workers once per task)."""

    def __init__(self, base_data, success_rms_deg):
        self.base_data, self.success_rms_deg = base_data, success_rms_deg

    def __call__(self, plans):
        return runner.run_chunk(self.base_data, plans, self.success_rms_deg)
