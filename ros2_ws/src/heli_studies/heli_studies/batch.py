"""A batch of planned runs on an engine: chunked into tasks, computed, returned in plan order. No ROS import."""

import math

from heli_studies import runner


def chunked(plans, chunk):
    return [plans[i:i + chunk] for i in range(0, len(plans), chunk)]


def default_chunk(n_runs, workers):
    """About eight tasks per worker (load balance, and a lost worker costs little), at most 50 runs each."""
    return max(1, min(50, math.ceil(n_runs / (8 * max(1, workers)))))


def execute(study, plans, engine, progress=None, store=None):
    """Rows of `plans` on `engine`, in plan order. With a RunStore (store.py) of these plans: only the runs
    it does not hold yet are flown, each chunk is written to it as it completes, and every row is rebuilt
    from it (a resumed study's table is an uninterrupted one's)."""
    if store is None:
        chunk = study.chunk or default_chunk(len(plans), engine.workers)
        tasks = chunked(plans, chunk)
        results = _map(study, engine, tasks, progress)
        return [row for rows in results for row in rows]
    todo = [i for i in range(len(plans)) if not store.done(i)]
    if progress is not None and len(todo) < len(plans):
        progress(len(plans) - len(todo))
    chunk = study.chunk or default_chunk(len(todo), engine.workers)
    positions = chunked(todo, chunk)
    tasks = [[plans[i] for i in p] for p in positions]
    _map(study, engine, tasks, progress, on_result=lambda t, rows: store.add(positions[t], rows))
    return [store.row(i) for i in range(len(plans))]


def _map(study, engine, tasks, progress, on_result=None):
    if not tasks:
        return []
    return engine.map(_ChunkTask(study.base_data, study.success_rms_deg), tasks, sizes=[len(t) for t in tasks],
                      on_done=progress, on_result=on_result)


class _ChunkTask:
    """A picklable callable: the rows of one chunk of runs (shipped to the workers once per task)."""

    def __init__(self, base_data, success_rms_deg):
        self.base_data, self.success_rms_deg = base_data, success_rms_deg

    def __call__(self, plans):
        return runner.run_chunk(self.base_data, plans, self.success_rms_deg)
