"""heli_regression: feeds a bag's measured state and reference into a fresh controller, in lockstep, and
reports per servo axis the largest |recomputed - recorded| servo command.

A fresh RiseControllerNode flying the bag's law (the law whose internals message the bag holds:
rise_state for RISE, super_twisting_state for super-twisting; in this process, under a namespace of its
own so that a stack running on the same ROS domain neither hears it nor is heard) receives, tick by tick
from the first recorded controller start (internals tick 0), the recorded measured_state of the tick and
the reference stamped with it, over its ordinary subscriptions; the next tick is sent once it has
computed. Gains: those the recorded controller used at every tick (the internals message carries them,
so a gain change during the flight is replayed at the same tick, and a recorded reset too), or the ones
given with --gain NAME ROLL PITCH YAW (--k/--beta/--alpha/--d: the RISE law's, and D). With the recorded
gains the difference is exactly zero; with other gains it shows what the change does.

A real-time bag is replayed without ROS (heli_bags.realtime_replay): each recorded command is recomputed by
the bag's law at the command's own stamp, from the measurement and the reference it names
(measurement_stamp/measurement_tick, reference_stamp), restarting t0 where the internals message shows a
tick 0 (bumpless from the previous recorded command) and changing gains where they changed. Open loop: the
recorded measurements are those of the real flight, whatever the new gains command.

    heli_regression out/run/bag                       # must print 0 for every axis
    heli_regression out/run/bag --k 5.6 2.6 9.5       # what doubling K would have commanded
    heli_regression out/run/bag --k 3 1.3 4.75 --tolerance 1e-3 --json diff.json
    heli_regression out/st/bag --gain k1 0.4 0.5 0.6  # a super-twisting flight with another k1
"""

import json
import math
import os
import sys
import time

from heli_control.laws.registry import law_of_gain
from heli_offline.run_outputs import CliParser, fail, guarded
from heli_runtime.topics import MEASURED_STATE, REFERENCE, SERVO_COMMAND

from heli_bags.errors import BagError
from heli_bags.msgtypes import REFERENCE_TYPE, STATE_TYPE, typestore
from heli_bags.reader import open_bag
from heli_bags.stack import (
    bag_law,
    bag_timing,
    find_namespace,
    first_by_key,
    inputs_by_stamp,
    read_stack_messages,
    stamp_ns,
)

SERVOS = ('delta_lon', 'delta_lat', 'delta_ped')
RISE_OPTIONS = ('k', 'beta', 'alpha', 'd')     # the shorthand options --k ... of --gain NAME
TICK_TIMEOUT = 1.0      # wall s without the controller's answer before the tick is sent again
TICK_RETRIES = 5


def recorded_ticks(bag):
    """(the law the bag flew, the recorded controller ticks in order: dicts with the command, its
    controller state, and the measurement and reference it was computed from (as CDR-ready messages),
    counts). Lockstep bags only."""
    ns = find_namespace(bag)
    msgs = read_stack_messages(bag, ns, need_controller_state=True)
    law = bag_law(bag, ns)
    commands = msgs[SERVO_COMMAND]
    if bag_timing(bag, commands) != 'lockstep':
        raise BagError(f'{bag.path}: recorded in realtime; its replay is realtime_regression, these ticks '
                              'are those of a lockstep bag (each command computed from the inputs of one stamp)')
    meas, refs = inputs_by_stamp(msgs)
    states = first_by_key(msgs[law.state_topic], lambda s: stamp_ns(s.header.stamp))
    seen, ticks, incomplete = set(), [], 0
    for c in commands:
        key = (stamp_ns(c.header.stamp), c.measurement_tick, stamp_ns(c.measurement_stamp))
        if key in seen or c.mode != 0:
            continue
        seen.add(key)
        m_ns = key[2]
        m, r, s = meas.get((c.measurement_tick, m_ns)), refs.get(m_ns), states.get(key[0])
        if m is None or r is None or s is None:
            incomplete += 1
            continue
        ticks.append({'command': c, 'state': s, 'measured': m, 'reference': r, 'stamp_ns': key[0]})
    ticks.sort(key=lambda t: t['stamp_ns'])
    first = next((i for i, t in enumerate(ticks) if t['state'].tick == 0), None)
    if first is None:
        raise BagError(f'{bag.path}: no controller start ({law.state_topic} tick 0) recorded: the integrators '
                              "of the recorded controller cannot be reproduced")
    return law, ticks[first:], {'skipped_before_start': first, 'incomplete_ticks': incomplete}


def control_rate(bag, ticks):
    scenario = bag.custom_json('scenario') or {}
    if 'control_rate' in scenario:
        return float(scenario['control_rate'])
    stamps = [t['stamp_ns'] for t in ticks[:1000]]
    diffs = sorted(b - a for a, b in zip(stamps, stamps[1:]) if b > a)
    if not diffs:
        raise BagError(f'{bag.path}: cannot tell the control rate (no scenario in custom_data, '
                              'fewer than two ticks)')
    return 1e9 / diffs[len(diffs) // 2]


def _gains_of(law, state, overrides):
    """The gains of a recorded tick: the state message's fields; a gain the message does not carry (the
    anti-windup `windup_limit` in a bag recorded before the internals held it) takes its declared default
    unless given."""
    rules = law.gain_rules()
    g = {name: [float(v) for v in (getattr(state, name) if hasattr(state, name) else rules[name].default)]
         for name in law.parameter_names}
    g.update({k: [float(v) for v in v_] for k, v_ in overrides.items() if v_ is not None})
    return g


def check_overrides(law, overrides, where):
    """ValueError naming a given gain that is not one of `law`'s (`where`: the bag)."""
    for name, value in overrides.items():
        if name not in law.parameter_names:
            owners = law_of_gain(name)
            whose = f"a gain of law {', '.join(owners)}" if owners else 'no gain of any law'
            raise ValueError(f"gain {name} {value}: {whose}; {where} flew law {law.name!r} (its gains: "
                             f"{', '.join(law.parameter_names)})")


def realtime_regression(bag, overrides, progress=None):
    """The replay of the real-time bag `bag` (heli_bags.realtime_replay), at the recorded gains or with
    `overrides`; returns the result dict (run_regression's keys, and the real-time replay's counts)."""
    from heli_bags import realtime_replay
    law, handed = realtime_replay.read_realtime_bag(bag)
    rate = control_rate(bag, [{'stamp_ns': h.stamp_ns} for h in handed if h.active])
    check_overrides(law, overrides, bag.path)
    started = time.perf_counter()
    fig = realtime_replay.replay(law, 1.0 / rate, handed, lambda state: _gains_of(law, state, overrides), progress)
    wall = time.perf_counter() - started
    if fig['first_state'] is None:
        raise BagError(f'{bag.path}: no controller start ({law.state_topic} tick 0) recorded with the measurement '
                       'and reference its command names: the integrators of the recorded controller cannot be '
                       'reproduced')
    t0 = fig['first_ns']

    def since(ns_):
        return None if ns_ is None else (ns_ - t0) / 1e9
    names = law.parameter_names
    first_state = fig['first_state']
    return {
        'bag': str(bag.path), 'law': law.name, 'timing': 'realtime', 'ticks': fig['ticks'],
        'control_rate_hz': rate, 'clock_start_s': t0 / 1e9, 't_first_s': 0.0, 't_last_s': since(fig['last_ns']),
        'gains': 'given' if overrides else 'recorded', 'overrides': overrides, 'open_loop': True,
        'initial_gains': {n: fig['first_gains'][n] for n in names},
        'recorded_initial_gains': {n: [float(v) for v in getattr(first_state, n)] for n in names
                                   if hasattr(first_state, n)},
        'gain_changes_replayed': fig['gain_changes'], 'resets_replayed': fig['restarts'],
        'neutral_commands': fig['neutral_commands'],
        'max_abs_difference': fig['max_abs_difference'],
        'max_at_s': {k: since(v) for k, v in fig['max_at_ns'].items()},
        'first_difference_s': since(fig['first_difference_ns']),
        'identical': all(w == 0.0 for w in fig['max_abs_difference'].values()),
        'refused_inputs': {}, 'wall_time_s': wall, 'bag_note': bag.note,
        'skipped_before_start': fig['skipped_before_start'], 'not_replayed': fig['not_replayed'],
        'without_internals': fig['without_internals'],
    }


def run_regression(bag_path, overrides=None, recover=False, domain_id=None, progress=None):
    """Recompute every recorded tick; returns the result dict (per-axis max differences and more)."""
    import rclpy
    from rclpy.context import Context
    from rclpy.node import Node
    from rclpy.parameter import Parameter
    from std_srvs.srv import Trigger

    from heli_control.rise_controller_node import RiseControllerNode
    from heli_msgs.msg import AttitudeReference, AttitudeState
    from heli_runtime.node_main import make_executor, middleware_defaults
    from heli_runtime.topics import RESET_SERVICE, STREAM_QOS

    overrides = {k: v for k, v in (overrides or {}).items() if v is not None}
    with open_bag(bag_path, recover=recover) as bag:
        from heli_bags.realtime_replay import recorded_timing
        if recorded_timing(bag) == 'realtime':
            return {**realtime_regression(bag, overrides, progress), 'bag': str(bag_path)}
        law, ticks, info = recorded_ticks(bag)
        rate = control_rate(bag, ticks)
        note = bag.note
    check_overrides(law, overrides, bag_path)
    names = law.parameter_names
    store = typestore()

    def cdr(msg, msgtype):
        return bytes(store.serialize_cdr(msg, msgtype))

    middleware_defaults()
    context = Context()
    if domain_id is None:
        domain_id = int(os.environ.get('ROS_DOMAIN_ID', '0'))
    rclpy.init(context=context, domain_id=domain_id)
    namespace = f'/heli_regression_{os.getpid()}'
    gains = _gains_of(law, ticks[0]['state'], overrides)
    try:
        # The recorded samples were signed with the run's key, which ended with the run: the replay, a
        # recomputation inside this process, opts out of their authentication.
        params = [Parameter('timing_mode', value='lockstep'), Parameter('rate', value=float(rate)),
                  Parameter('law', value=law.name), Parameter('command_auth', value='off')]
        params += [Parameter(name, value=gains[name]) for name in names]
        try:
            controller = RiseControllerNode(context=context, namespace=namespace, parameter_overrides=params)
        except ValueError as exc:
            raise ValueError(f'controller refused the gains: {exc}') from None
        feeder = Node('heli_regression', context=context, namespace=namespace)
        meas_pub = feeder.create_publisher(AttitudeState, MEASURED_STATE, STREAM_QOS)
        ref_pub = feeder.create_publisher(AttitudeReference, REFERENCE, STREAM_QOS)
        reset = feeder.create_client(Trigger, f'{namespace}/rise_controller/{RESET_SERVICE[2:]}')
        executor = make_executor('events', context)
        executor.add_node(controller)
        executor.add_node(feeder)
        answers = {}    # (tick, stamp) -> the servo values (the controller refills one message per step)
        controller.step_listeners.append(
            lambda command, state, meas, ref: answers.__setitem__(
                (meas.tick, stamp_ns(meas.header.stamp)),
                (command.delta_lon, command.delta_lat, command.delta_ped)))
        deadline = time.monotonic() + 10.0
        while meas_pub.get_subscription_count() < 1 or ref_pub.get_subscription_count() < 1:
            if time.monotonic() > deadline:
                raise RuntimeError('the fresh controller did not subscribe within 10 s')
            executor.spin_once(timeout_sec=0.01)

        worst = [0.0, 0.0, 0.0]
        worst_at = [None, None, None]
        first_diff = None
        applied = dict(gains)
        gain_changes, resets = 0, 0
        started = time.perf_counter()
        for i, tick in enumerate(ticks):
            state = tick['state']
            if i > 0:
                wanted = _gains_of(law, state, overrides)
                changed = [Parameter(n, value=wanted[n]) for n in names if wanted[n] != applied[n]]
                if changed:
                    results = controller.set_parameters(changed)
                    bad = [r.reason for r in results if not r.successful]
                    if bad:
                        at = tick['stamp_ns'] / 1e9
                        raise ValueError(f'controller refused the recorded gains at t = {at:.3f} s: {bad[0]}')
                    applied = wanted
                    gain_changes += 1
                if state.tick == 0:
                    if not reset.wait_for_service(timeout_sec=5.0):
                        raise RuntimeError('the fresh controller offers no reset service')
                    future = reset.call_async(Trigger.Request())
                    executor.spin_until_future_complete(future, timeout_sec=5.0)
                    resets += 1
            m, r = tick['measured'], tick['reference']
            key = (m.tick, stamp_ns(m.header.stamp))
            meas_bytes = cdr(m, STATE_TYPE)
            ref_pub.publish(cdr(r, REFERENCE_TYPE))
            meas_pub.publish(meas_bytes)
            tries, sent = 0, time.monotonic()
            while key not in answers:
                executor.spin_once(timeout_sec=0.1)
                if key not in answers and time.monotonic() - sent > TICK_TIMEOUT:
                    tries += 1
                    if tries > TICK_RETRIES:
                        raise RuntimeError(f'the fresh controller did not answer tick {m.tick} '
                                           f'(t = {key[1] / 1e9:.3f} s); refused inputs so far: '
                                           f'{controller.loop.refused_inputs}')
                    ref_pub.publish(cdr(r, REFERENCE_TYPE))
                    meas_pub.publish(meas_bytes)
                    sent = time.monotonic()
            command = answers.pop(key)
            rec = tick['command']
            for axis, (new, old) in enumerate(zip(command, (rec.delta_lon, rec.delta_lat, rec.delta_ped))):
                diff = abs(new - old) if math.isfinite(new) and math.isfinite(old) else math.inf
                if diff > worst[axis]:
                    worst[axis], worst_at[axis] = diff, tick['stamp_ns'] / 1e9
                if diff != 0.0 and first_diff is None:
                    first_diff = tick['stamp_ns'] / 1e9
            if progress and i % 5000 == 0 and i:
                progress(i, len(ticks))
        wall = time.perf_counter() - started
        refused = dict(controller.loop.refused_inputs)
    finally:
        rclpy.try_shutdown(context=context)
    first_state = ticks[0]['state']
    return {
        'bag': str(bag_path), 'law': law.name, 'ticks': len(ticks), 'control_rate_hz': rate,
        't_first_s': ticks[0]['stamp_ns'] / 1e9, 't_last_s': ticks[-1]['stamp_ns'] / 1e9,
        'gains': 'given' if overrides else 'recorded', 'overrides': overrides,
        'initial_gains': {n: gains[n] for n in names},
        'recorded_initial_gains': _gains_of(law, first_state, {}),
        'gain_changes_replayed': gain_changes, 'resets_replayed': resets,
        'max_abs_difference': dict(zip(SERVOS, worst)), 'max_at_s': dict(zip(SERVOS, worst_at)),
        'first_difference_s': first_diff, 'identical': all(w == 0.0 for w in worst),
        'refused_inputs': refused, 'wall_time_s': wall, 'bag_note': note, **info,
    }


def summary_lines(result):
    lines = [f"{result['bag']}: {result['ticks']} control ticks, t = {result['t_first_s']:.3f} to "
             f"{result['t_last_s']:.3f} s at {result['control_rate_hz']:g} Hz, recomputed in "
             f"{result['wall_time_s']:.1f} s"]
    if result.get('timing') == 'realtime':
        lines.append(f"real-time bag: each command recomputed at its own stamp from the measurement and reference "
                     f"it names (t from the first, clock {result['clock_start_s']:.3f} s); "
                     f"{result['resets_replayed']} restart(s) of t0 replayed")
        if result['not_replayed']:
            lines.append(f"  {result['not_replayed']} command(s) not compared: their measurement or reference is "
                         'not in the bag (the replay resumes at the next restart)')
        if result['gains'] == 'given':
            lines.append('  open loop: the recorded measurements are the real flight\'s; they do not respond to '
                         'the recomputed commands')
    g = result['initial_gains']
    lines.append(f"law {result['law']}, " + ('gains given: ' if result['gains'] == 'given' else 'gains as recorded: ')
                 + ', '.join(f'{n.upper() if n in ("k", "d") else n} {g[n]}' for n in g)
                 + (f" ({result['gain_changes_replayed']} recorded gain change(s) replayed)"
                    if result['gain_changes_replayed'] else ''))
    lines.append('max |recomputed - recorded| servo command:')
    for servo in SERVOS:
        d = result['max_abs_difference'][servo]
        at = result['max_at_s'][servo]
        lines.append(f'  {servo:9s}  {d:.6g}' + (f'  (at t = {at:.3f} s)' if d else ''))
    if result['identical']:
        lines.append('identical: the controller reproduces every recorded command exactly')
    else:
        lines.append(f"differs from t = {result['first_difference_s']:.3f} s on")
    return lines


def build_parser():
    parser = CliParser(prog='heli_regression', description=__doc__)
    parser.add_argument('bag', help='bag folder (with metadata.yaml) or .mcap file, recorded in lockstep or '
                        'in real time')
    for name, what in (('k', 'K'), ('beta', 'beta'), ('alpha', 'alpha'), ('d', 'D')):
        parser.add_argument(f'--{name}', type=float, nargs=3, metavar=('ROLL', 'PITCH', 'YAW'),
                            help=f'{what} for every tick instead of the recorded one (--gain {name} ...)')
    parser.add_argument('--gain', nargs=4, action='append', default=[], metavar=('NAME', 'ROLL', 'PITCH', 'YAW'),
                        help="a gain of the bag's law for every tick instead of the recorded one (repeatable)")
    parser.add_argument('--tolerance', type=float, help='exit with status 1 if a difference exceeds this')
    parser.add_argument('--json', help='also write the result to this JSON file')
    parser.add_argument('--domain-id', type=int, help='ROS domain of the fresh controller (default: the '
                        'environment; its namespace keeps it apart from a running stack anyway)')
    parser.add_argument('--recover', action='store_true', help='read a bag whose recording was killed')
    return parser


@guarded
def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    overrides = {name: getattr(args, name) for name in RISE_OPTIONS if getattr(args, name) is not None}
    for name, *values in args.gain:
        try:
            overrides[name] = [float(v) for v in values]
        except ValueError:
            parser.error(f'--gain {name}: expected three numbers, got {" ".join(values)}')
    try:
        result = run_regression(args.bag, overrides, args.recover, args.domain_id,
                                progress=lambda i, n: print(f'  ... {i} of {n} ticks', file=sys.stderr))
    except BagError as exc:
        fail(str(exc))
    except RuntimeError as exc:
        fail(f'{args.bag}: {exc}', code=1)
    if result['bag_note']:
        print(f"warning: {result['bag_note']}", file=sys.stderr)
    for line in summary_lines(result):
        print(line)
    if args.json:
        with open(args.json, 'w', encoding='utf-8') as fh:
            json.dump(result, fh, indent=2, default=str)
            fh.write('\n')
    if args.tolerance is not None and any(d > args.tolerance for d in result['max_abs_difference'].values()):
        print(f'regression: a difference exceeds the tolerance {args.tolerance:g}', file=sys.stderr)
        return 1
    return 0


if __name__ == '__main__':
    sys.exit(main())
