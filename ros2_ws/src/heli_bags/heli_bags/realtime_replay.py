"""The regression replay of a real-time bag: every recorded command paired with the inputs it names, and the
law stepped again on exactly those. No ROS import: `pair_commands` and `replay` work on decoded messages
(any objects with their fields), `read_realtime_bag` reads them from a bag for heli_regression.

A real-time controller steps its law when a measurement arrives, at its own clock's time, with the newest
reference it has accepted (heli_control.controller_loop.RealtimeDriver), so nothing in the timing of the
streams says which reference a step used. The command says it: `measurement_stamp` and `measurement_tick`
name the measurement, `reference_stamp` the reference, and its own stamp is the time the law stepped at
(ControllerLoop.step(now_ns, ...)). The law's internals message of the same stamp (rise_state,
super_twisting_state) gives the rest of what the controller did at that step: a restart of t0 (its tick
0: activation, recovery from the failsafe, a reset, a held initial state) and the gains in force.

`pair_commands` puts the recorded commands in the order the controller handed them out (by stamp; at
equal stamps in log order, which is the order of publication) and pairs each active one with its
measurement, reference and internals. `replay` runs a fresh controller of the law (the registry's
compiled form, what the node runs) through them:

- a tick 0 restarts the law, bumpless, from the command in force: the previous recorded command, active
  or neutral (zero, servo centre, before the first one, as the node starts);
- gains that differ from the previous step's are set before the step (a restart takes them at once, as
  the node applies pending gains before a pending reset);
- each step is the law's `advance` at the command's stamp on the paired measurement and reference.

At the recorded gains every command comes out exactly as recorded. With other gains the difference is
open loop: the recorded measurements are those of the real flight, which did not fly the new commands.
A step whose measurement or reference is not in the bag cannot be stepped: the replay resumes at the
next restart, the ticks between not compared (`not_replayed`). A step without its internals message is
stepped with the gains in force and no restart (`without_internals`).
"""

from typing import NamedTuple

import numpy as np

from heli_runtime.topics import MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE

from heli_bags.errors import BagError
from heli_bags.msgtypes import COMMAND_TYPE, type_hash
from heli_bags.stack import (
    bag_law,
    bag_timing,
    find_namespace,
    first_by_key,
    read_stack_messages,
    stack_topic,
    stamp_ns,
)

NS_PER_S = 1_000_000_000
MODE_ACTIVE = 0     # heli_msgs/ServoCommand.MODE_ACTIVE
SERVOS = ('delta_lon', 'delta_lat', 'delta_ped')


class Handed(NamedTuple):
    """One recorded command in hand-out order: a neutral one (`measured` etc. None), or a step with the
    measurement, reference and internals it is paired with (None where the bag lacks it)."""

    command: object
    measured: object = None
    reference: object = None
    state: object = None

    @property
    def active(self):
        return self.command.mode == MODE_ACTIVE

    @property
    def stamp_ns(self):
        return stamp_ns(self.command.header.stamp)

    @property
    def delta(self):
        c = self.command
        return (float(c.delta_lon), float(c.delta_lat), float(c.delta_ped))


def pair_commands(commands, measurements, references, states):
    """The commands (decoded ServoCommands, in log order) in hand-out order, each active one paired with
    the measurement of its (measurement_tick, measurement_stamp), the reference of its reference_stamp and
    the internals message of its own stamp. A retransmitted duplicate is dropped."""
    meas = first_by_key(measurements, lambda m: (m.tick, stamp_ns(m.header.stamp)))
    refs = first_by_key(references, lambda r: stamp_ns(r.header.stamp))
    internals = first_by_key(states, lambda s: stamp_ns(s.header.stamp))
    seen, ordered = set(), []
    for c in commands:
        key = (stamp_ns(c.header.stamp), c.mode, c.measurement_tick, stamp_ns(c.measurement_stamp))
        if key not in seen:
            seen.add(key)
            ordered.append(c)
    ordered.sort(key=lambda c: stamp_ns(c.header.stamp))     # stable: log order at equal stamps
    out = []
    for c in ordered:
        if c.mode != MODE_ACTIVE:
            out.append(Handed(c))
            continue
        stamp = stamp_ns(c.header.stamp)
        out.append(Handed(c, meas.get((c.measurement_tick, stamp_ns(c.measurement_stamp))),
                          refs.get(stamp_ns(c.reference_stamp)), internals.get(stamp)))
    return out


def _vector(values):
    return np.array(values, dtype=np.float64).reshape(3)


def replay(law, period, handed, gains_of, progress=None):
    """Step a fresh `law` (heli_control.laws.law.Law) of control period `period` (s) through `handed`
    (pair_commands' list); `gains_of(state)` gives the gains {name: [3 floats]} to fly at a step with that
    internals message (the recorded ones, or some replaced). Returns the figures: per servo the largest
    |recomputed - recorded| and its stamp (ns), the first differing stamp, and the counts."""
    controller, applied, in_force = None, None, (0.0, 0.0, 0.0)
    synced = False          # the fresh controller's state is the recorded one's (from a restart on)
    worst, worst_at, first_diff = [0.0, 0.0, 0.0], [None, None, None], None
    counts = {'ticks': 0, 'restarts': 0, 'gain_changes': 0, 'neutral_commands': 0, 'skipped_before_start': 0,
              'not_replayed': 0, 'without_internals': 0}
    first_ns = last_ns = None
    first_gains = first_state = None
    for i, h in enumerate(handed):
        if progress and i and i % 5000 == 0:
            progress(i, len(handed))
        if not h.active:
            counts['neutral_commands'] += 1
            in_force = h.delta
            continue
        state = h.state
        restart = state is not None and state.tick == 0
        if h.measured is None or h.reference is None:
            counts['not_replayed' if controller is not None else 'skipped_before_start'] += 1
            synced = False
        elif not (synced or restart):
            counts['not_replayed' if controller is not None else 'skipped_before_start'] += 1
        else:
            if state is not None:
                wanted = gains_of(state)
                if controller is None:
                    controller = law.compiled(law.create_gains(wanted), period)
                    first_gains, first_state = wanted, state
                elif wanted != applied:
                    controller.set_gains(law.create_gains(wanted))
                    counts['gain_changes'] += 1
                applied = wanted
            else:
                counts['without_internals'] += 1
            if restart:
                controller.reset(in_force)
                counts['restarts'] += 1
                synced = True
            m, r = h.measured, h.reference
            stamp = h.stamp_ns
            delta = controller.advance(stamp / NS_PER_S, _vector(m.eta), _vector(m.eta_dot), _vector(r.eta_r),
                                       _vector(r.eta_r_dot))
            counts['ticks'] += 1
            first_ns = stamp if first_ns is None else first_ns
            last_ns = stamp
            for axis, (new, old) in enumerate(zip(delta, h.delta)):
                diff = abs(new - old) if np.isfinite(new) and np.isfinite(old) else np.inf
                if diff > worst[axis]:
                    worst[axis], worst_at[axis] = float(diff), stamp
                if diff != 0.0 and first_diff is None:
                    first_diff = stamp
        in_force = h.delta
    return {'max_abs_difference': dict(zip(SERVOS, worst)), 'max_at_ns': dict(zip(SERVOS, worst_at)),
            'first_difference_ns': first_diff, 'first_ns': first_ns, 'last_ns': last_ns,
            'first_gains': first_gains, 'first_state': first_state, **counts}


def lacks_reference_stamp(definition):
    """True when a recorded ServoCommand definition (the bag's schema text: the message first, then its
    dependencies after '=' lines) has no reference_stamp field: a bag from before the field."""
    own = definition.split('\n=', 1)[0]
    return not any(line.split('#', 1)[0].split()[1:2] == ['reference_stamp'] for line in own.splitlines())


def recorded_timing(bag):
    """'lockstep' or 'realtime': custom_data's, else told from the bag's first commands."""
    if bag.custom_data.get('timing') in ('lockstep', 'realtime'):
        return bag.custom_data['timing']
    topic = stack_topic(find_namespace(bag), SERVO_COMMAND)
    if topic not in bag.topics:
        return 'lockstep'       # recorded_ticks names what is missing
    commands = []
    for _, _, data in bag.messages(topics=[topic]):
        commands.append(bag.decode(topic, data))
        if len(commands) >= 1000:
            break
    return bag_timing(bag, commands)


def read_realtime_bag(bag):
    """What the replay of the real-time bag `bag` (an open heli_bags.reader.Bag) needs: (the law it flew,
    pair_commands' list). BagError naming what the bag lacks."""
    ns = find_namespace(bag)
    law = bag_law(bag, ns)
    state_topic = law.state_topic if law is not None else 'rise_state'
    needs = {SERVO_COMMAND: 'the commands to recompute', MEASURED_STATE: 'the measurements the commands name',
             REFERENCE: 'the references the commands name', state_topic: "the controller's restarts and gains"}
    for role, why in needs.items():
        info = bag.topics.get(stack_topic(ns, role))
        if info is None or info.count == 0 or (role == state_topic and law is None):
            raise BagError(f'{bag.path}: recorded in realtime without {stack_topic(ns, role)} ({why}), which the '
                           'real-time replay needs')
    info = bag.topics[stack_topic(ns, SERVO_COMMAND)]
    if (info.definition and info.digest != type_hash(COMMAND_TYPE)
            and lacks_reference_stamp(info.definition)):
        raise BagError(f'{bag.path}: recorded in realtime before ServoCommand carried reference_stamp: the bag '
                       'does not say which reference each command was computed from, which the real-time '
                       'replay needs')
    msgs = read_stack_messages(bag, ns, need_controller_state=True, without=(TRUE_STATE,))
    handed = pair_commands(msgs[SERVO_COMMAND], msgs[MEASURED_STATE], msgs[REFERENCE], msgs[state_topic])
    return law, handed
