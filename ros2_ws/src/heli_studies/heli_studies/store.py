"""The completed runs of a study, kept in its output folder as they come in, so that an interrupted study
can go on where it stopped (`./heli study ... --resume`). No ROS import.

`completed_runs.jsonl` in the study's folder: a header line naming the study (its name, kind, a hash of
its base scenario mapping and success rule, a hash of its plans, the run count), then one line per
completed run, appended and flushed chunk by chunk as the engine hands the chunks back:

    {"key": <run key>, "index": 3, "core": <core version>, "metrics": {<the metric columns of its row>}}

A run's key is a content hash of what determines its metrics: the base scenario mapping, the run's
overrides (in order), its seed, the success rule and the core's version (`core_version`), so a line is
only ever reused for the same run on the same core. The other columns of a row (index, seed, variant,
drawn values, overrides) come from the run's plan; a row rebuilt from a line is the row the run gave,
value for value (JSON keeps floats exactly).

A line cut short by a hard kill is ignored on reading, and cut off before the next append.
"""

import hashlib
import importlib.util
import json
from pathlib import Path

import numpy as np

from heli_runtime.config_schema import ConfigError
from heli_runtime.jit import sources_digest

from heli_studies import runner

RUNS_FILE = 'completed_runs.jsonl'
FORMAT = 'heli-study-runs/1'


def core_version():
    """The digest of the compiled core's sources: heli_offline/fast_simulation.py, heli_sim/compiled_plant.py,
    every plant model's and every law's compiled source, in the order the kernel's own cache folder is named
    after, prefixed by the core in use (numba or the pure-Python fallback)."""
    from heli_control.laws.registry import kernel_sources
    from heli_sim.models.registry import model_sources

    files = [_module_file('heli_offline.fast_simulation'), _module_file('heli_sim.compiled_plant'),
             *model_sources(), *kernel_sources()]
    kind = 'numba' if runner.core_name().startswith('numba') else 'python'
    return f'{kind}-{sources_digest([Path(f).resolve() for f in files])}'


def _module_file(name):
    spec = importlib.util.find_spec(name)
    if spec is None or spec.origin is None:
        raise ImportError(f'{name}: not installed')
    return spec.origin


def plain_json(obj):
    """`json` default: numpy scalars and arrays as plain numbers and lists."""
    if isinstance(obj, (np.floating, np.integer, np.bool_)):
        return obj.item()
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    raise TypeError(f'not JSON serialisable: {obj!r}')


def digest(document):
    """sha256 (hex) of a JSON document in canonical form (mapping keys sorted, floats in their exact
    shortest form)."""
    text = json.dumps(document, sort_keys=True, separators=(',', ':'), default=plain_json, allow_nan=True)
    return hashlib.sha256(text.encode('utf-8')).hexdigest()


def base_hash(study):
    return digest({'base': study.base_data, 'success_rms_deg': study.success_rms_deg})


def plans_hash(plans):
    return digest([[p.index, p.seed, p.variant, p.group, list(p.values.items()), list(p.overrides.items())]
                   for p in plans])


def run_key(study, plan, core):
    """The content hash of one run (see the module doc)."""
    return digest({'base': study.base_data, 'overrides': list(plan.overrides.items()), 'seed': plan.seed,
                   'success_rms_deg': study.success_rms_deg, 'core': core})


def study_header(study, plans):
    return {'format': FORMAT, 'study': study.name, 'kind': study.kind, 'base': base_hash(study),
            'plans': plans_hash(plans), 'runs': len(plans)}


# What a header names, in the order a refusal lists what differs.
_IDENTITY = (('study', 'name'), ('kind', 'kind'), ('base', 'base scenario hash'), ('runs', 'runs'),
             ('plans', 'plans hash'))


def _shown(key, value):
    """A header value in a refusal: a hash by its first 12 digits, a name quoted."""
    if key in ('base', 'plans') and isinstance(value, str):
        return value[:12]
    return repr(value)


class RunStore:
    """The completed runs of one study in its output folder. `load` reads, with `resume`, the runs file
    there after checking it is this study's (it writes nothing); `start` then opens the file for the
    runs to come: appending to the one read, or a new one (a fresh study)."""

    def __init__(self, path, study, plans, core):
        self.path, self.plans, self.core = path, plans, core
        self.header = study_header(study, plans)
        self.keys = [run_key(study, p, core) for p in plans]
        self.metrics = {}           # run key -> metric columns, of this core
        self.other_core = 0         # lines of the file made by another core version (not reused)
        self.resumed = False        # a runs file was read
        self._cut = None            # the length to cut the file to before appending (a line cut short)
        self._fh = None

    @classmethod
    def load(cls, out_dir, study, plans, resume=False):
        out_dir = Path(out_dir)
        store = cls(out_dir / RUNS_FILE, study, plans, core_version())
        if resume and store.path.exists():
            store._read(out_dir)
        return store

    def start(self):
        if self.resumed:
            if self._cut is not None:
                with open(self.path, 'r+b') as fh:
                    fh.truncate(self._cut)
            self._fh = open(self.path, 'a', encoding='utf-8')
        else:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._fh = open(self.path, 'w', encoding='utf-8')
            self._fh.write(json.dumps(self.header) + '\n')
            self._fh.flush()

    def _read(self, out_dir):
        header = self.header
        text = self.path.read_text(encoding='utf-8')
        lines = text.split('\n')
        try:
            found = json.loads(lines[0])
            if not isinstance(found, dict) or found.get('format') != FORMAT:
                raise ValueError('no header')
        except ValueError:
            raise ConfigError(f'--resume: {self.path} is not a study runs file (its first line is not a '
                              f'{FORMAT} header); nothing was changed in {out_dir}') from None
        differ = [f'{what} {_shown(k, found.get(k))} there, {_shown(k, header[k])} here' for k, what in _IDENTITY
                  if found.get(k) != header[k]]
        if differ:
            raise ConfigError(f'--resume: {out_dir} holds another study\'s runs ({"; ".join(differ)}); '
                              'nothing was changed there')
        wanted = set(self.keys)
        for line in lines[1:]:
            try:
                entry = json.loads(line)
                key, core, metrics = entry['key'], entry['core'], entry['metrics']
            except (ValueError, KeyError, TypeError):
                continue            # the empty tail, or a line cut short by a hard kill
            if core != self.core:
                self.other_core += 1
            elif key in wanted:
                self.metrics[key] = metrics
        if not text.endswith('\n'):
            # A line cut short is dropped before the next append, which then starts on a line of its own.
            self._cut = len(text[:text.rfind('\n') + 1].encode('utf-8'))
        self.resumed = True

    def done(self, i):
        """True when plan i's run is in the store."""
        return self.keys[i] in self.metrics

    def kept(self):
        """How many of the study's runs the store holds."""
        return sum(1 for k in self.keys if k in self.metrics)

    def add(self, indices, rows):
        """The rows of plans `indices` (positions in the plan list), written and flushed as one chunk."""
        lines = []
        for i, row in zip(indices, rows):
            metrics = {c: row[c] for c in runner.METRIC_COLUMNS}
            lines.append(json.dumps({'key': self.keys[i], 'index': self.plans[i].index, 'core': self.core,
                                     'metrics': metrics}, default=plain_json, allow_nan=True) + '\n')
        self._fh.write(''.join(lines))
        self._fh.flush()
        for i, row in zip(indices, rows):
            self.metrics[self.keys[i]] = {c: row[c] for c in runner.METRIC_COLUMNS}

    def row(self, i):
        """The table row of plan i from its stored metrics."""
        return {**runner.plan_columns(self.plans[i]), **self.metrics[self.keys[i]]}

    def close(self):
        if self._fh is not None:
            self._fh.close()
            self._fh = None


def kept_on_disk(out_dir, study, plans):
    """How many of the study's runs the runs file of `out_dir` holds (0 when it has none or is another's)."""
    try:
        return RunStore.load(out_dir, study, plans, resume=True).kept()
    except ConfigError:
        return 0
