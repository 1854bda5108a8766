"""The offline closed loop: the plant, the noise, the reference and the RISE law, without ROS.

Per control tick k (time t_k = k Tc): measure the true state with noise, evaluate the reference, compute
delta_k, hold it over `substeps` RK4 steps of the plant. With the scenario's `transport_delay_ticks` n,
the plant holds delta_{k-n} instead (neutral servos for k < n), through the same DelayLine as the plant
node. With the scenario's `actuators` the plant passes what it holds through its servo model
(heli_sim.actuators) at every RK4 step. The ROS lockstep mode performs exactly these operations in the
same order across four nodes, so the two agree to rounding.
"""

import math
import time

import numpy as np

from heli_sim.delay import DelayLine
from heli_sim.plant import Plant

from heli_offline.trajectory import Trajectory


def fast_path_refusal(scenario):
    """Why the compiled fast path of the offline loop cannot run `scenario` (None if it can): it has
    no transport delay line, so a delayed scenario must take run_offline. The dispatcher asks this."""
    if scenario.transport_delay_ticks:
        return (f'transport_delay_ticks = {scenario.transport_delay_ticks}: the fast path has no delay '
                'line; use run_offline')
    return None


class LoopLog:
    """What `closed_loop` logged, one row per control tick run (`count` of them): the plant time t_k, the
    true state before the tick's substeps, the reference, the measurement and the command; the plant
    time of a divergence (None if none) and the wall time."""

    def __init__(self, count, t, eta, eta_dot, eta_r, delta, eta_m, eta_dot_m, divergence_time, wall):
        self.count, self.t, self.eta, self.eta_dot, self.eta_r = count, t, eta, eta_dot, eta_r
        self.delta, self.eta_m, self.eta_dot_m = delta, eta_m, eta_dot_m
        self.divergence_time, self.wall = divergence_time, wall


def closed_loop(scenario, command, ticks=None, progress=None):
    """The discrete loop of `scenario` for `ticks` control ticks (default: its duration), with the servo
    command of tick k chosen by `command(k, t, eta_m, eta_dot_m, eta_r, eta_r_dot) -> delta (3,)`.

    Per tick: measure (true state plus the tick's noise row), evaluate the reference at the plant's time,
    ask `command`, pass its answer through the scenario's transport delay, and take `substeps` RK4 steps
    with it held, checking for divergence after each step (the loop stops at the first). The logged delta
    is `command`'s answer (before the delay). Returns a LoopLog."""
    plant = Plant(scenario.model, scenario.disturbance, scenario.physics_rate, scenario.initial_state,
                  scenario.actuators)
    noise = scenario.noise
    noise.reset()
    delay = DelayLine(scenario.transport_delay_ticks)
    n = scenario.control_ticks if ticks is None else int(ticks)
    substeps = scenario.substeps
    limit = math.radians(scenario.divergence_limit_deg)
    log = {name: np.full((n, 3), np.nan) for name in ('eta', 'eta_dot', 'eta_r', 'delta', 'eta_m', 'eta_dot_m')}
    t_log = np.full(n, np.nan)
    divergence_time = None
    started = time.perf_counter()
    count = n
    for k in range(n):
        t = plant.t
        eta, eta_dot = plant.eta, plant.eta_dot
        eta_m, eta_dot_m = noise.apply(eta, eta_dot)
        eta_r, eta_r_dot = scenario.reference.evaluate(t)[:2]
        delta = command(k, t, eta_m, eta_dot_m, eta_r, eta_r_dot)
        t_log[k] = t
        log['eta'][k], log['eta_dot'][k], log['eta_r'][k] = eta, eta_dot, eta_r
        log['delta'][k], log['eta_m'][k], log['eta_dot_m'][k] = delta, eta_m, eta_dot_m
        applied = delay.push(delta) if delay.ticks else delta
        for _ in range(substeps):
            x = plant.step(applied)
            if not (plant.is_finite() and abs(x[0]) < limit and abs(x[1]) < limit and abs(x[2]) < limit):
                divergence_time = plant.t
                break
        if divergence_time is not None:
            count = k + 1
            break
        if progress is not None and k % 5000 == 0:
            progress(k / n)
    wall = time.perf_counter() - started
    return LoopLog(count, t_log[:count], log['eta'][:count], log['eta_dot'][:count], log['eta_r'][:count],
                   log['delta'][:count], log['eta_m'][:count], log['eta_dot_m'][:count], divergence_time, wall)


def run_offline(scenario, progress=None):
    """Simulate `scenario` with its law's Python reference; stops early at a divergence. Returns a
    Trajectory (meta: timing)."""
    controller = scenario.law.reference(scenario.gains, scenario.control_period)

    def law(k, t, eta_m, eta_dot_m, eta_r, eta_r_dot):
        return controller.step(t, eta_m, eta_dot_m, eta_r, eta_r_dot).delta

    run = closed_loop(scenario, law, progress=progress)
    count = run.count
    simulated = count / scenario.control_rate
    return Trajectory(t=np.arange(count) / scenario.control_rate, eta=run.eta, eta_dot=run.eta_dot,
                      eta_r=run.eta_r, delta=run.delta, eta_measured=run.eta_m, eta_dot_measured=run.eta_dot_m,
                      divergence_time=run.divergence_time,
                      meta={'source': 'offline', 'engine': 'python', 'wall_time_s': run.wall,
                            'real_time_factor': simulated / run.wall if run.wall > 0 else None})
