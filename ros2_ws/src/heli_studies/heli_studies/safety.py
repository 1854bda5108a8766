"""Offline studies of the loop's safety behaviour: failsafe survival, recovery transients, gain changes.
No ROS import; deterministic (the scenario's seeds).

The closed loop is the offline simulation's (`heli_offline.simulation.closed_loop`) with the
controller node's decisions modelled tick by tick:

- an input loss from `t_loss`: the plant holds the last command (no new one arrives) until the
  controller's watchdog sees no input for `input_timeout`, then the failsafe commands the neutral
  command (heli_control.neutral.NeutralCommand) every tick; when the inputs return (`t_back`) the law
  restarts at t0 from the command in force (bumpless: `reset(hold)`) or from zero (`reset()`);
- a deactivate at `t_loss` with no return: the neutral command at once;
- a run-time gain change at `t_gains`.

`survival` is the time from the fault to the plant's crash (an attitude beyond the scenario's
divergence limit), or None if it survives the horizon.
"""

import copy
import math
from dataclasses import dataclass

import numpy as np

from heli_control.neutral import NeutralCommand
from heli_control.reference import ConstantReference
from heli_offline.simulation import closed_loop


@dataclass
class Fault:
    kind: str = 'none'          # 'none', 'loss' (inputs lost; back at t_back, or never), 'deactivate'
    t_loss: float = math.inf
    t_back: float = math.inf
    input_timeout: float = 0.25


@dataclass
class Flight:
    t: np.ndarray
    eta: np.ndarray
    eta_r: np.ndarray
    delta: np.ndarray
    crash_time: float
    gain_step: np.ndarray = None   # command change attributable to the gain change at its tick
    recovery_tick: int = None

    @property
    def e1(self):
        return self.eta_r - self.eta


def hover(scenario):
    """The scenario with a constant zero reference (hover at level attitude), same noise and disturbance."""
    out = copy.copy(scenario)
    out.reference = ConstantReference((0.0, 0.0, 0.0))
    return out


def fault_test_scenario(control_rate=250.0):
    """The scenario of the separate-process fault tests (test_fault_injection.py): the paper's, in hover
    (reference 0), without disturbance, the paper's 50 dB noise given as sigma, control at 250 Hz."""
    from heli_offline.scenario import load_scenario
    paper = load_scenario('paper', {'control_rate': control_rate})
    sigma_deg = np.degrees(paper.noise.sigma)
    return load_scenario('paper', {
        'control_rate': control_rate,
        'reference': {'shape': 'constant'},
        'disturbance': {'enabled': False},
        'noise': {'sigma_eta_deg': sigma_deg[:3].tolist(), 'sigma_eta_dot_deg': sigma_deg[3:].tolist(),
                  'seed': int(paper.noise.seed)},
    })


def fly(scenario, duration, fault=Fault(), neutral=None, bumpless=True, t_gains=None, new_gains=None,
        t_reset=None):
    """Fly `scenario` for `duration` s with `fault` (and a ~/reset at `t_reset`, a gain change to
    `new_gains` at `t_gains`); returns a Flight (stops at a crash)."""
    neutral = neutral or NeutralCommand()
    controller = scenario.law.reference(scenario.gains, scenario.control_period)   # the scenario's law
    tc = scenario.control_period
    k_gains = None if t_gains is None else int(round(t_gains * scenario.control_rate))
    k_reset = None if t_reset is None else int(round(t_reset * scenario.control_rate))
    node = {'state': 'active', 'held': np.zeros(3), 'gain_step': None, 'recovery_tick': None}

    def decide(k, t, eta_m, eta_dot_m, eta_r, eta_r_dot):
        """The controller node's command at tick k: the law, the neutral command, or nothing new."""
        state = node['state']
        if fault.kind == 'deactivate' and t >= fault.t_loss:
            state = 'neutral'
        elif fault.kind == 'loss' and fault.t_loss <= t < fault.t_back:
            state = 'neutral' if t >= fault.t_loss + fault.input_timeout else 'silent'
        elif state != 'active':
            # Inputs back: recovery at this tick, from the command in force or from zero.
            controller.reset(node['held'] if bumpless else None)
            state = 'active'
            node['recovery_tick'] = k
        if k == k_reset:
            controller.reset(node['held'] if bumpless else None)
            node['recovery_tick'] = k
        if state == 'active':
            if k == k_gains:
                old = copy.deepcopy(controller).step(t, eta_m, eta_dot_m, eta_r, eta_r_dot).delta
                if bumpless:
                    controller.set_gains(new_gains)
                else:
                    controller.gains = new_gains
            node['held'] = controller.step(t, eta_m, eta_dot_m, eta_r, eta_r_dot).delta
            if k == k_gains:
                node['gain_step'] = node['held'] - old
            neutral.observe(node['held'], tc)
        elif state == 'neutral':
            node['held'] = neutral.value()
        node['state'] = state
        return node['held']       # 'silent': no new command, the plant holds the last one

    run = closed_loop(scenario, decide, ticks=int(round(duration * scenario.control_rate)))
    return Flight(run.t, run.eta, run.eta_r, run.delta, run.divergence_time, node['gain_step'],
                  node['recovery_tick'])


def survival(scenario, kind, mode, t_fault=50.0, horizon=30.0, time_constant=0.5, trim=(0.0, 0.0, 0.0),
             input_timeout=0.25):
    """Seconds from a fault ('kill': inputs lost for good; 'deactivate') at `t_fault` to the crash with
    neutral mode `mode`; None if the helicopter is still flying `horizon` s after the fault."""
    fault = Fault('loss' if kind == 'kill' else 'deactivate', t_loss=t_fault, input_timeout=input_timeout)
    flight = fly(scenario, t_fault + horizon, fault, NeutralCommand(mode, trim, time_constant))
    return None if flight.crash_time is None else flight.crash_time - t_fault


def recovery_excursion(scenario, bumpless, t_loss=50.0, loss=0.5, mode='hold_filtered', window=5.0,
                       time_constant=0.5, trim=(0.0, 0.0, 0.0), input_timeout=0.25):
    """Largest |e1| per axis, rad, over `window` s after the recovery from an input loss of `loss` s
    (or, with loss 0, after a ~/reset at t_loss), the command step at the recovery tick, and |e1| at
    that tick (what the loss itself left)."""
    neutral = NeutralCommand(mode, trim, time_constant)
    if loss > 0:
        fault = Fault('loss', t_loss=t_loss, t_back=t_loss + loss, input_timeout=input_timeout)
        flight = fly(scenario, t_loss + loss + window, fault, neutral, bumpless)
    else:
        flight = fly(scenario, t_loss + window, Fault(), neutral, bumpless, t_reset=t_loss)
    k = flight.recovery_tick
    if flight.crash_time is not None and (k is None or flight.crash_time < flight.t[k] + window):
        return None, None, None
    after = np.abs(flight.e1[k:])
    return after.max(axis=0), flight.delta[k] - flight.delta[k - 1], after[0]
