"""A bag of the heli stack read back as its closed loop: the stack's messages by role, the control ticks
(each command with the true state, measurement and reference of its tick), and the `Trajectory` that
metrics and figures read, built the way the one-process harness builds it, so that a bag's report equals
the run's own.
"""

from heli_control.laws.registry import LAWS
from heli_offline.trajectory import Trajectory
from heli_runtime.topics import MEASURED_STATE, REFERENCE, SERVO_COMMAND, TRUE_STATE

from heli_bags.errors import BagError
from heli_bags.errors import one_line as _one_line
from heli_bags.msgtypes import COMMAND_TYPE, REFERENCE_TYPE, STATE_TYPE, typestore


def stamp_ns(stamp):
    """A builtin_interfaces/Time as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def find_namespace(bag):
    """The namespace the stack was recorded under: '/' unless its servo_command topic lives elsewhere."""
    if '/' + SERVO_COMMAND in bag.topics:
        return '/'
    found = sorted(t for t, info in bag.topics.items() if t.rsplit('/', 1)[-1] == SERVO_COMMAND)
    if len(found) == 1:
        return found[0][:-len(SERVO_COMMAND)]
    return '/'


def stack_topic(namespace, name):
    return namespace.rstrip('/') + '/' + name


def bag_timing(bag, commands=None):
    """'lockstep' or 'realtime': from custom_data, else from the commands (lockstep stamps a command
    with its measurement's time)."""
    timing = bag.custom_data.get('timing')
    if timing in ('lockstep', 'realtime'):
        return timing
    if commands:
        same = all(stamp_ns(c.header.stamp) == stamp_ns(c.measurement_stamp) for c in commands[:1000])
        return 'lockstep' if same else 'realtime'
    return 'lockstep'


def bag_law(bag, namespace=None):
    """The registered law (heli_control.laws.law.Law) whose internals message the bag holds, or None."""
    ns = find_namespace(bag) if namespace is None else namespace
    return next((law for law in LAWS.values() if stack_topic(ns, law.state_topic) in bag.topics), None)


def read_stack_messages(bag, namespace=None, need_controller_state=False, without=()):
    """Decoded stack messages by role: {'true_state': [...], 'measured_state': [...], 'reference': [...],
    'servo_command': [...]} in log order, types checked; with `need_controller_state` also the
    controller's internals under the topic of the law the bag flew ('rise_state': [...] for RISE; BagError
    when the bag holds no law's). `without`: roles neither read nor required (a real flight has no
    true_state)."""
    ns = find_namespace(bag) if namespace is None else namespace
    roles = {TRUE_STATE: STATE_TYPE, MEASURED_STATE: STATE_TYPE, REFERENCE: REFERENCE_TYPE,
             SERVO_COMMAND: COMMAND_TYPE}
    for role in without:
        roles.pop(role, None)
    if need_controller_state:
        law = bag_law(bag, ns)
        if law is None:
            raise BagError(f"{bag.path}: no controller internals recorded (no topic "
                           f"{', '.join(stack_topic(ns, law.state_topic) for law in LAWS.values())})")
        roles[law.state_topic] = law.state_type
    # servo_command first: "no control command" is the most telling error.
    for role in sorted(roles, key=lambda r: r != SERVO_COMMAND):
        bag.require(stack_topic(ns, role), roles[role])
    by_topic = {stack_topic(ns, r): r for r in roles}
    out = {r: [] for r in roles}
    store = typestore()
    decode = store.deserialize_cdr
    for topic, _, data in bag.messages(topics=list(by_topic)):
        role = by_topic[topic]
        try:
            out[role].append(decode(data, roles[role]))
        except Exception as exc:
            raise BagError(f'{bag.mcap_path}: a message on {topic} does not decode as {roles[role]}: '
                           f'{type(exc).__name__}: {_one_line(exc)}') from None
    return out


def first_by_key(messages, key):
    """{key(m): m} keeping the first message of each key (a retransmitted duplicate is dropped)."""
    out = {}
    for m in messages:
        out.setdefault(key(m), m)
    return out


def inputs_by_stamp(msgs):
    """The controller's inputs of a bag: measurements by (tick, stamp ns), references by stamp ns."""
    return (first_by_key(msgs[MEASURED_STATE], lambda m: (m.tick, stamp_ns(m.header.stamp))),
            first_by_key(msgs[REFERENCE], lambda r: stamp_ns(r.header.stamp)))


def control_ticks(msgs, timing):
    """The control ticks of a recording, the harness's way: one per computed command (retransmitted
    duplicates dropped), in order, each with the true state, measurement and reference of its tick.

    Returns (ticks, info): ticks is a list of (command, true_state, measured, reference) tuples.
    lockstep: only the commands the plant applied (the next tick's state exists, or the plant crashed
    integrating it), as the harness keeps them; the reference is the one stamped with the measurement's
    time. realtime: every command; the reference is the one its reference_stamp names, the newest the
    controller had accepted (a newer one may be in the bag, stamped before the command but received after
    it). A tick whose measurement or reference the bag lacks is incomplete.
    """
    true_by_tick, crash_ns, crash_tick = {}, None, None
    for m in msgs[TRUE_STATE]:
        if m.tick not in true_by_tick and m.status == 0:
            true_by_tick[m.tick] = m
        if m.status != 0 and crash_ns is None:
            crash_ns, crash_tick = stamp_ns(m.header.stamp), m.tick
    meas, refs = inputs_by_stamp(msgs)
    seen, commands = set(), []
    for c in msgs[SERVO_COMMAND]:
        key = (stamp_ns(c.header.stamp), c.measurement_tick, stamp_ns(c.measurement_stamp))
        if key not in seen:
            seen.add(key)
            commands.append(c)
    commands.sort(key=lambda c: (stamp_ns(c.header.stamp), c.measurement_tick))
    last_tick = max(true_by_tick) if true_by_tick else -1
    ticks, missing, unapplied = [], 0, 0
    for c in commands:
        tick, m_ns = c.measurement_tick, stamp_ns(c.measurement_stamp)
        if timing == 'lockstep' and tick + 1 not in true_by_tick and tick != crash_tick:
            unapplied += 1      # computed for the final published state: never applied by the plant
            continue
        state = true_by_tick.get(tick)
        measured = meas.get((tick, m_ns))
        ref = refs.get(m_ns if timing == 'lockstep' else stamp_ns(c.reference_stamp))
        if state is None or measured is None or ref is None:
            missing += 1
            continue
        ticks.append((c, state, measured, ref))
    info = {'commands': len(commands), 'unapplied_commands': unapplied, 'incomplete_ticks': missing,
            'last_state_tick': last_tick,
            'divergence_time': None if crash_ns is None else crash_ns / 1e9}
    return ticks, info


def read_trajectory(bag, namespace=None):
    """The bag's closed-loop run as a Trajectory, sampled as the one-process harness samples it."""
    import numpy as np
    msgs = read_stack_messages(bag, namespace)
    timing = bag_timing(bag, msgs[SERVO_COMMAND])
    ticks, info = control_ticks(msgs, timing)
    if not ticks:
        raise BagError(f'{bag.path}: no control tick with its true state, measurement and reference '
                       f'({info["commands"]} commands, {info["incomplete_ticks"]} incomplete)')
    stamps = [c.header.stamp for c, _, _, _ in ticks]
    t = np.array([s.sec + s.nanosec * 1e-9 for s in stamps])   # the harness's expression, bit for bit
    eta = np.array([s.eta for _, s, _, _ in ticks], dtype=float)
    eta_dot = np.array([s.eta_dot for _, s, _, _ in ticks], dtype=float)
    meta = {'source': 'bag', 'bag': str(bag.path), 'timing': timing, **info}
    if bag.recovered:
        meta['recovered'] = bag.note
    recorded_rev = bag.custom_data.get('git_revision')
    if recorded_rev:
        meta['recorded_git_revision'] = recorded_rev
    traj = Trajectory(
        t=t, eta=eta[:, :3], eta_dot=eta_dot[:, :3],
        eta_r=np.array([r.eta_r for _, _, _, r in ticks], dtype=float),
        delta=np.array([(c.delta_lon, c.delta_lat, c.delta_ped) for c, _, _, _ in ticks], dtype=float),
        eta_measured=np.array([m.eta for _, _, m, _ in ticks], dtype=float),
        eta_dot_measured=np.array([m.eta_dot for _, _, m, _ in ticks], dtype=float),
        divergence_time=info['divergence_time'], meta=meta)
    if timing == 'realtime':
        start = traj.t[0]
        traj.meta['clock_start_s'] = float(start)
        traj.t = traj.t - start     # as the harness does for realtime runs
        if traj.divergence_time is not None:
            # The crashed state's stamp is a clock time as well: the same time since the start.
            traj.divergence_time = traj.divergence_time - start
    return traj
