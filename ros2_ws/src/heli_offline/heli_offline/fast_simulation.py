"""The offline closed loop compiled with numba: the same operations as `simulation.run_offline`, in the
same order, 60 to 100 times as fast on this machine (`./heli bench study`). No ROS import.

Per control tick k (plant time t_k = (k substeps) h): the measurement is the true state plus the tick's
noise row, the reference is evaluated at t_k, the scenario's law gives delta_k, and the plant takes
`substeps` RK4 steps of h with delta_k held, checking for divergence after each step. The kernel is the
loop only: it steps the law with the law's compiled `kernel` (heli_control.laws.law.Law; the loop is
compiled once per registered law, as a function of its own, `_run_chunk_<law>`, whose `law_axis` is that
law's kernel: each law's machine code has its own cache entry) and the plant with
heli_sim.compiled_plant.advance_steps, the compiled functions of the controller node and the plant node,
and everything else comes from the project's one implementation of it:

- the reference from the scenario's reference class (`evaluate_many` over the chunk's tick times, whose
  formulas are those of its `evaluate(t)`);
- the noise from the scenario's `SensorNoise` (`sample_many`, a bulk draw equal to successive draws);
- the disturbance coefficients and frequency, the model constants, its C_delta matrix and its choices
  (`rotor_speed_source`, `a33`, `m22`, `c_delta` through the matrix) from the scenario's objects;
- the metrics from `metrics.metrics_from_window`, the function `compute_metrics` ends in.

The right-hand side (`HelicopterModel.acceleration`, `Plant.step`) and each law (its `reference` class)
exist as the pure-Python classes, the readable reference, and once compiled beside them;
test_fast_simulation.py holds the loop to the reference (equal trajectories to 1e-9 rad over 100 s,
equal divergence times).

API: `run_fast(scenario) -> Trajectory`, `run_metrics(scenario) -> dict` (the metrics of the run without
keeping its trajectory), `warm_up() -> seconds`.

The kernel is compiled with `cache=True`. numba keys a cached function on its own file only, so the
kernel's cache folder is named after the contents of this file and of those it inlines (the plant's, every
registered model's and every registered law's; heli_runtime.jit.kernel_cache): an edit of any compiles the
kernel again, with no cache to delete.
"""

import math
import time
import types
from collections import OrderedDict, deque

import numpy as np

from heli_control.laws.registry import LAWS, kernel_sources
from heli_runtime.jit import kernel_cache
from heli_sim import compiled_plant
from heli_sim.actuators import Actuators
from heli_sim.compiled_plant import advance_steps, advance_steps_actuated, model_arguments, njit
from heli_sim.models.registry import model_sources

from heli_offline.metrics import compute_metrics, metrics_from_window
from heli_offline.simulation import fast_path_refusal, run_offline
from heli_offline.trajectory import Trajectory

__all__ = ['model_arguments', 'run_fast', 'run_metrics', 'warm_up']

# Ticks per kernel call in run_metrics: bounds the memory of a run to a few such chunks plus the window.
METRICS_CHUNK_TICKS = 4096


# The kernel inlines the law's and the plant's compiled functions, whose source files numba's cache does not
# watch: its cache folder is named after the sources it is compiled from (heli_runtime.jit.kernel_cache).
# error_model='numpy': a division by zero gives inf/NaN (IEEE, the divergence check then stops the run)
# instead of a Python ZeroDivisionError; the check numba otherwise puts before every division costs a
# third of the kernel's time (measured) and no result changes.
KERNEL_CACHE = kernel_cache(__file__, (compiled_plant.__file__, *model_sources(), *kernel_sources()))


def law_axis(e2, first, state, gains, i, period):
    """Stands for the law's kernel (Law.kernel) in `_chunk_loop`; each law's compiled loop binds its own."""
    raise NotImplementedError('law_axis is bound per law in the compiled loop')


@njit(cache=True, nogil=True, error_model='numpy', inline='always')
def _advance_ideal(x0, x1, x2, x3, x4, x5, tick, steps, h, d0, d1, d2, limit, mp, flags, dist, freq, servo_params,
                   servo_state, mixed):
    """The plant of ideal actuators: `advance_steps`, the servo arguments unused."""
    return advance_steps(x0, x1, x2, x3, x4, x5, tick, steps, h, d0, d1, d2, limit, mp, flags, dist, freq)


def plant_advance(x0, x1, x2, x3, x4, x5, tick, steps, h, d0, d1, d2, limit, mp, flags, dist, freq, servo_params,
                  servo_state, mixed):
    """Stands for the plant's advance in `_chunk_loop`: `_advance_ideal` or `advance_steps_actuated`."""
    raise NotImplementedError('plant_advance is bound per plant kind in the compiled loop')


def _chunk_loop(x, ctrl, ticks, ref, noise, mp, flags, dist, freq, gains, h, substeps, period, limit,
               out_eta, out_eta_dot, out_delta, out_eta_m, out_eta_dot_m, servo_params, servo_state, mixed):
    """Run the control ticks of one chunk; returns how many ran (fewer when the plant diverged).

    The law (`law_axis`, bound per law by `_compiled_loop`) keeps its state in `ctrl`
    (Law.kernel_state_rows, 3) and reads its gains from `gains` (Law.kernel_gains). State carried across
    chunks, updated in place: x (6,) plant state; ctrl; ticks (3,) int64: plant tick, law started (0/1),
    diverged (0/1, the plant tick of the divergence then in ticks[0]). Inputs per tick j: ref[j] =
    (eta_r, eta_r_dot), noise[j] (6 channels). Outputs per tick j: the true state before the tick's
    substeps, delta_j, the measurement. With actuators (the loop compiled with `advance_steps_actuated`) the
    servos' targets and positions are carried in `servo_state`, their figures in `servo_params`; the loop of
    ideal actuators takes and ignores them."""
    m = ref.shape[0]
    for j in range(m):
        # Measure, then the law, axis by axis.
        for i in range(3):
            out_eta[j, i] = x[i]
            out_eta_dot[j, i] = x[3 + i]
            out_eta_m[j, i] = x[i] + noise[j, i]
            out_eta_dot_m[j, i] = x[3 + i] + noise[j, 3 + i]
        first = ticks[1] == 0
        ticks[1] = 1
        for i in range(3):
            e1 = ref[j, i] - out_eta_m[j, i]
            e2 = (ref[j, 3 + i] - out_eta_dot_m[j, i]) + e1
            out_delta[j, i] = law_axis(e2, first, ctrl, gains, i, period)
        # The plant: `substeps` RK4 steps with delta held (compiled_plant.advance_steps, through the servos
        # with actuators), stopping at the first beyond the attitude limit or not finite.
        state, taken, within = plant_advance(x[0], x[1], x[2], x[3], x[4], x[5], ticks[0], substeps, h,
                                             out_delta[j, 0], out_delta[j, 1], out_delta[j, 2], limit, mp,
                                             flags, dist, freq, servo_params, servo_state, mixed)
        for i in range(6):
            x[i] = state[i]
        ticks[0] += taken
        if not within:
            ticks[2] = 1
            return j + 1
    return m


def _compiled_loop(law, actuated=False):
    """`_chunk_loop` compiled for `law`: the same code under the name `_run_chunk_<law>` (with actuators
    `_run_chunk_<law>_actuated`), with `law_axis` bound to the law's kernel and `plant_advance` to the
    plant's. numba resolves globals when it compiles and keys its cache on the function's name, so each
    law and plant kind gets its own machine code and cache entry."""
    name = f'_run_chunk_{law.name}' + ('_actuated' if actuated else '')
    namespace = dict(_chunk_loop.__globals__, law_axis=law.kernel,
                     plant_advance=advance_steps_actuated if actuated else _advance_ideal)
    function = types.FunctionType(_chunk_loop.__code__, namespace, name)
    function.__qualname__ = name
    function.__doc__ = _chunk_loop.__doc__
    return njit(cache=True, nogil=True, error_model='numpy')(function)


# The compiled loop of each registered law, for ideal actuators and through the servo model (compiled, or
# loaded from the cache, at its first call).
RUN_CHUNK = {name: _compiled_loop(law) for name, law in LAWS.items()}
RUN_CHUNK_ACTUATED = {name: _compiled_loop(law, actuated=True) for name, law in LAWS.items()}


class _Loop:
    """The kernel's arguments for one scenario, and the state it carries from chunk to chunk."""

    def __init__(self, scenario):
        self.mp, self.flags = model_arguments(scenario.model)
        # Fresh writable arrays: numba compiles a read-only or strided array as another type.
        self.dist = np.array(scenario.disturbance.coefficients, dtype=float).reshape(6)
        self.freq = float(scenario.disturbance.frequency)
        actuators = scenario.actuators
        self.run_chunk = (RUN_CHUNK if actuators is None else RUN_CHUNK_ACTUATED)[scenario.law.name]
        if actuators is None:   # unused by the loop of ideal actuators: arrays of the loop's types
            self.servo_params, self.servo_state, self.mixed = np.zeros((4, 1)), np.zeros((2, 1)), 0
        else:
            servos = Actuators(actuators, 1.0 / float(scenario.physics_rate))   # Plant's servos
            self.servo_params, self.servo_state, self.mixed = servos.kernel_arguments()
        self.gains = scenario.law.kernel_gains(scenario.gains)
        self.h = 1.0 / float(scenario.physics_rate)   # Plant.h
        self.substeps = int(scenario.substeps)
        self.period = float(scenario.control_period)  # the law's period
        self.limit = math.radians(scenario.divergence_limit_deg)
        self.x = np.array([float(v) for v in np.asarray(scenario.initial_state, dtype=float).reshape(6)])
        self.ctrl = np.zeros((scenario.law.kernel_state_rows, 3))
        self.ticks = np.zeros(3, dtype=np.int64)
        self.reference = scenario.reference
        self.noise = scenario.noise
        self.noise.reset()
        self.n = int(scenario.control_ticks)
        self.k = 0   # next control tick

    @property
    def diverged(self):
        return bool(self.ticks[2])

    @property
    def divergence_time(self):
        return int(self.ticks[0]) * self.h if self.diverged else None   # Plant.t after the failing step

    def run(self, m, out):
        """Run the next m control ticks into `out` (five (>= m, 3) arrays); returns (ticks run, eta_r)."""
        ref = _reference_chunk(self.reference, self.k, m, self.substeps, self.h)
        eta_r = ref[:, :3]
        noise = np.ascontiguousarray(self.noise.sample_many(m))
        done = self.run_chunk(self.x, self.ctrl, self.ticks, ref, noise, self.mp, self.flags, self.dist,
                          self.freq, self.gains, self.h, self.substeps, self.period, self.limit, *out,
                          self.servo_params, self.servo_state, self.mixed)
        self.k += done
        return done, np.array(eta_r[:done])   # the caller's own, writable copy


# The reference of a chunk depends only on the reference's parameters and the chunk's tick times, and a
# study's runs mostly share both: the (ticks, 6) arrays of recent chunks are kept, read-only, and
# evaluated again only for a new reference or timing. Bounded in bytes (a whole-run chunk of run_fast
# is 50 000 x 6 doubles, 2.4 MB, for the paper's 100 s at 500 Hz).
_REFERENCE_CACHE = OrderedDict()
_REFERENCE_CACHE_BYTES = 64 * 2 ** 20


def _parameter_key(value):
    """A hashable, exact key of one reference attribute, or None for a kind this cache does not know."""
    if isinstance(value, (bool, int, float, str)) or value is None:
        return (type(value).__name__, value)
    if isinstance(value, np.ndarray) and value.dtype.kind in 'fiub':
        return ('ndarray', value.dtype.str, value.shape, value.tobytes())
    if isinstance(value, (tuple, list)):
        items = tuple(_parameter_key(v) for v in value)
        return None if any(i is None for i in items) else (type(value).__name__, items)
    return None


def _reference_key(reference):
    """The cache key of a reference object: its class and every attribute, or None (not cached) when an
    attribute is of a kind whose value the key cannot hold exactly."""
    attributes = getattr(reference, '__dict__', None)
    if attributes is None:
        return None
    items = tuple((name, _parameter_key(v)) for name, v in sorted(attributes.items()))
    if any(k is None for _, k in items):
        return None
    return (type(reference).__module__, type(reference).__qualname__, items)


def _reference_chunk(reference, k0, m, substeps, h):
    """[eta_r, eta_r_dot] at control ticks k0 .. k0 + m - 1, (m, 6), C-contiguous and read-only (cached or
    not, so that the kernel is compiled for one array type)."""
    key = _reference_key(reference)
    if key is not None:
        key = (key, k0, m, substeps, h)
        ref = _REFERENCE_CACHE.get(key)
        if ref is not None:
            _REFERENCE_CACHE.move_to_end(key)
            return ref
    times = (np.arange(k0, k0 + m, dtype=np.int64) * substeps) * h   # Plant.t = tick h
    eta_r, eta_r_dot = _reference_many(reference, times)
    ref = np.ascontiguousarray(np.concatenate([eta_r, eta_r_dot], axis=1))
    ref.flags.writeable = False
    if key is not None and ref.nbytes <= _REFERENCE_CACHE_BYTES:
        _REFERENCE_CACHE[key] = ref
        while sum(r.nbytes for r in _REFERENCE_CACHE.values()) > _REFERENCE_CACHE_BYTES:
            _REFERENCE_CACHE.popitem(last=False)
    return ref


def _reference_many(reference, times):
    """eta_r and eta_r_dot at `times`, (N, 3) each: the class's `evaluate_many`, or for a reference class
    that offers only `evaluate(t)`, that per time."""
    if hasattr(reference, 'evaluate_many'):
        return reference.evaluate_many(times)[:2]
    rows = [reference.evaluate(float(t))[:2] for t in times]
    return (np.array([r[0] for r in rows], dtype=float).reshape(-1, 3),
            np.array([r[1] for r in rows], dtype=float).reshape(-1, 3))


def _outputs(m):
    return tuple(np.empty((m, 3)) for _ in range(5))


def run_fast(scenario):
    """Simulate `scenario` with the compiled core: the Trajectory `run_offline` gives (same fields and
    meta keys; meta engine 'numba'). Stops early at a divergence. A scenario the kernel does not cover
    (`simulation.fast_path_refusal`: a transport delay) runs on the pure-Python loop instead (meta engine
    'python'), so a caller never gets a run that silently left a part of its scenario out."""
    if fast_path_refusal(scenario):
        return run_offline(scenario)
    started = time.perf_counter()
    loop = _Loop(scenario)
    n = loop.n
    eta, eta_dot, delta, eta_m, eta_dot_m = out = _outputs(n)
    count, eta_r = loop.run(n, out) if n > 0 else (0, np.empty((0, 3)))
    wall = time.perf_counter() - started
    simulated = count / scenario.control_rate
    return Trajectory(t=(np.arange(n) / scenario.control_rate)[:count], eta=eta[:count], eta_dot=eta_dot[:count],
                      eta_r=eta_r, delta=delta[:count], eta_measured=eta_m[:count],
                      eta_dot_measured=eta_dot_m[:count], divergence_time=loop.divergence_time,
                      meta={'source': 'offline', 'engine': 'numba', 'wall_time_s': wall,
                            'real_time_factor': simulated / wall if wall > 0 else None})


def run_metrics(scenario, chunk_ticks=METRICS_CHUNK_TICKS):
    """`compute_metrics(run_fast(scenario), scenario.metrics_window)`, computed while the run goes without
    keeping its trajectory: memory holds the chunks that may still fall in the steady-state window
    (the last `metrics_window` seconds, not known before the run ends, as it may diverge) and the
    running peak |delta|. A scenario the kernel does not cover (see run_fast) takes the pure-Python loop.
    """
    if not (isinstance(chunk_ticks, int) and chunk_ticks > 0):
        raise ValueError(f'chunk_ticks: expected a positive integer, got {chunk_ticks!r}')
    if fast_path_refusal(scenario):
        return compute_metrics(run_offline(scenario), scenario.metrics_window)
    loop = _Loop(scenario)
    rate = scenario.control_rate
    window = scenario.metrics_window
    out = _outputs(min(chunk_ticks, max(loop.n, 1)))
    kept = deque()            # (first tick, e1, delta) of the chunks that may reach into the window
    peak = np.zeros(3)
    count = 0
    while count < loop.n and not loop.diverged:
        done, eta_r = loop.run(min(chunk_ticks, loop.n - count), out)
        eta, delta = out[0][:done], out[2][:done]
        kept.append((count, eta_r - eta, delta.copy()))     # e1 as Trajectory.e1 computes it
        peak = np.maximum(peak, np.max(np.abs(delta), axis=0))
        count += done
        t_end = (count - 1) / rate
        # A chunk whose last tick is before t_end - window is before every later t_end - window too.
        while len(kept) > 1 and (kept[0][0] + len(kept[0][1]) - 1) / rate < t_end - window:
            kept.popleft()
    if count == 0:
        raise ValueError('compute_metrics: the trajectory holds no samples')
    t_end = float((count - 1) / rate)
    first = kept[0][0]
    t = np.arange(first, count) / rate
    steady = t >= t_end - window
    e1 = np.concatenate([c[1] for c in kept])[steady]
    delta = np.concatenate([c[2] for c in kept])[steady]
    return metrics_from_window(window, t_end, count, loop.divergence_time, e1, delta, peak)


def warm_up():
    """Compile the kernel, or load it from the cache; returns the seconds it took."""
    started = time.perf_counter()
    from heli_offline.scenario import load_scenario
    scenario = load_scenario('paper', {'duration': 0.01})
    run_fast(scenario)
    return time.perf_counter() - started
