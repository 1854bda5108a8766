"""heli_studies: many offline closed-loop runs of the heli stack, on Dask distributed. No ROS import.

    from heli_studies import run_study, load_study
    result = run_study('robustness', workers=2, runs=100)   # a shipped study, 100 runs instead of 1000
"""

__all__ = ['load_study', 'run_study']


def __getattr__(name):
    # Imported on first use, so that `heli_study` (cli.py) handles Ctrl-C from before its heavy imports on.
    if name == 'load_study':
        from heli_studies.spec import load_study
        return load_study
    if name == 'run_study':
        from heli_studies.study import run_study
        return run_study
    raise AttributeError(f'module {__name__!r} has no attribute {name!r}')
