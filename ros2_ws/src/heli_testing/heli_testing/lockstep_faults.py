"""Faults injected into the one-process lockstep stack at a chosen simulated tick (test support).

The stack of heli_bringup.harness.Stack runs in lockstep: the plant publishes the state of tick k and
waits for the command answering measurement_tick k, so anything that happens "at tick k" happens at the
same point of the loop in every run, and a faulted run can be compared with an unfaulted one (or with
the offline loop) value for value.

A fault sits between one subscription of a stack node and that node's callback (`Tap`): each sample the
executor delivers passes through the tap's rules, in order, before the node sees it (or instead of it).
The taps replace the rclpy Subscription's `callback` attribute, which both executors read at every
delivery; the node's own reader (heli_runtime.wire.reader: decode, refuse as malformed, hand to the
loop) stays what the last rule calls. Each sample is keyed by the tick of its header stamp (`tick_of`:
stamp / control period, None for a stamp off the grid or bytes without a stamp), which in lockstep is the
tick for every stream: the state's, the reference's (the reference generator stamps the /clock tick) and
the command's (the controller stamps its step with the measurement's stamp; a neutral command is stamped
with the node's clock, off the grid).

Rules (each `rule(tick, data, forward)`; `forward(data)` hands the sample on, not calling it drops it):
`DropFirst` (the first delivery of some ticks: a lost DDS sample; the plant's retransmit delivers it
again), `ReplaceFirst` (the first delivery replaced by other bytes: a corrupted sample), `Inject`
(extra samples before or after the real one of some ticks), `Flood` (after the real sample of each tick
of a range: copies of it, then copies of earlier ticks' samples), `Gate` (every sample from a tick on is
dropped until `open()`: a stopped stream), `AtTick` (an action before the first delivery of a tick) and
`HoldAtTick` (the samples of a tick are held while a service call started at their arrival runs, and
handed on when it answers: a service call that lands exactly at tick k).

`fly(scenario, domain_id, inject)` builds the stack, lets `inject(rig)` install taps and listeners,
spins until the run completes, and returns a `Flight`: the trajectory (as heli_bringup.harness.run_stack
returns it), every command the plant received (`CommandLog`: decoded, applied or not), every tick the
plant published (retransmits repeat a tick) and the counters of the four nodes, read before the stack is
closed.

`run_offline_with(scenario, edits)` is heli_offline.simulation.run_offline with edits of the law at chosen
ticks (a reset, a gain change), the offline counterpart of a run-time change at tick k.
"""

import time
from typing import NamedTuple

import numpy as np

from heli_bringup.harness import Stack, TrajectoryCollector
from heli_control.laws.rise.law import RiseController
from heli_offline.simulation import closed_loop
from heli_offline.trajectory import Trajectory
from heli_runtime import wire
from heli_runtime.wire import WireFormatError, decode_command, serialized_stamp_ns

NS_PER_S = 1_000_000_000
TRAJECTORY_FIELDS = ('t', 'eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured')


def period_ns(scenario):
    """The control period of `scenario` in integer ns (the stack's stamps are k times it)."""
    return int(round(NS_PER_S / scenario.control_rate))


def tick_of(data, tick_ns):
    """The tick of a serialized sample's header stamp (stamp / `tick_ns`), or None: bytes that carry no
    stamp, or a stamp off the tick grid."""
    try:
        ns = serialized_stamp_ns(data)
    except WireFormatError:
        return None
    tick, rest = divmod(ns, tick_ns)
    return tick if rest == 0 else None


def subscription(node, topic):
    """The rclpy Subscription of `node` whose topic's last name is `topic` ('measured_state', ...)."""
    found = [sub for sub in node.subscriptions if sub.topic_name.rsplit('/', 1)[-1] == topic]
    if len(found) != 1:
        names = sorted(sub.topic_name for sub in node.subscriptions)
        raise LookupError(f'{node.get_name()}: {len(found)} subscriptions on {topic!r} (it has {names})')
    return found[0]


class Tap:
    """Stands between the subscription of `node` on `topic` and its callback: each delivered sample runs
    through `rules` in order, the last one's forward calling the node's own callback.

    Counters: `received` (samples the executor delivered), `delivered` (samples the node got, injected
    ones included)."""

    def __init__(self, node, topic, tick_ns):
        self.sub = subscription(node, topic)
        self.topic = topic
        self.tick_ns = tick_ns
        self.callback = self.sub.callback        # the node's reader
        self.rules = []
        self.received = 0
        self.delivered = 0
        self.sub.callback = self.on_data

    def add(self, rule):
        """Append `rule`; returns it."""
        self.rules.append(rule)
        return rule

    def on_data(self, data):
        self.received += 1
        self._run(0, data)

    def _run(self, index, data):
        if index == len(self.rules):
            self.delivered += 1
            self.callback(data)
            return
        self.rules[index](tick_of(data, self.tick_ns), data, lambda sample: self._run(index + 1, sample))


class DropFirst:
    """Drops the first delivery of each of `ticks`; `dropped` lists the ticks dropped, in order."""

    def __init__(self, ticks):
        self.ticks = set(ticks)
        self.dropped = []

    def __call__(self, tick, data, forward):
        if tick in self.ticks and tick not in self.dropped:
            self.dropped.append(tick)
            return
        forward(data)


class ReplaceFirst:
    """The first delivery of each of `ticks` is replaced by `replace(data)` (bytes); `replaced` lists the
    ticks."""

    def __init__(self, ticks, replace):
        self.ticks = set(ticks)
        self.replace = replace
        self.replaced = []

    def __call__(self, tick, data, forward):
        if tick in self.ticks and tick not in self.replaced:
            self.replaced.append(tick)
            forward(self.replace(data))
            return
        forward(data)


class Inject:
    """At the first delivery of each of `ticks`, the samples `make(data)` (a list of bytes) are handed on
    too: before the real one (`before` true) or after it. `sent` counts them."""

    def __init__(self, ticks, make, before=True):
        self.ticks = set(ticks)
        self.make = make
        self.before = before
        self.seen = set()
        self.sent = 0

    def __call__(self, tick, data, forward):
        if tick not in self.ticks or tick in self.seen:
            forward(data)
            return
        self.seen.add(tick)
        extra = self.make(data)
        if not self.before:
            forward(data)
        for sample in extra:
            self.sent += 1
            forward(sample)
        if self.before:
            forward(data)


class Flood:
    """After the first delivery of each tick of `ticks`: `duplicates` copies of it, then, for each n of
    `back`, the sample of tick - n as it was first delivered (older stamps: out of order). `duplicated`
    and `replayed` count what was sent."""

    def __init__(self, ticks, duplicates=3, back=(1, 2)):
        self.ticks = set(ticks)
        self.duplicates = duplicates
        self.back = tuple(back)
        self.first = {}                          # tick -> bytes of its first delivery
        self.duplicated = 0
        self.replayed = 0

    def __call__(self, tick, data, forward):
        new = tick is not None and tick not in self.first
        if new:
            self.first[tick] = data
        forward(data)
        if not new or tick not in self.ticks:
            return
        for _ in range(self.duplicates):
            self.duplicated += 1
            forward(data)
        for n in self.back:
            old = self.first.get(tick - n)
            if old is not None:
                self.replayed += 1
                forward(old)


class Gate:
    """Drops every sample of tick `from_tick` or later (and samples without a tick) while closed; `open()`
    lets them through again. `dropped` counts the samples dropped."""

    def __init__(self, from_tick):
        self.from_tick = from_tick
        self.closed = True
        self.dropped = 0

    def open(self):
        self.closed = False

    def __call__(self, tick, data, forward):
        if self.closed and (tick is None or tick >= self.from_tick):
            self.dropped += 1
            return
        forward(data)


class AtTick:
    """Calls `action()` once, before the first delivery of `tick` is handed on."""

    def __init__(self, tick, action):
        self.tick = tick
        self.action = action
        self.done = False

    def __call__(self, tick, data, forward):
        if tick == self.tick and not self.done:
            self.done = True
            self.action()
        forward(data)


class HoldAtTick:
    """At the first delivery of `tick`, `start()` is called (it starts a service call and returns its
    rclpy Future); that sample and every later one are held until the future is done, then handed on in
    order. `response` is the call's result; `held` counts the samples that waited."""

    def __init__(self, tick, start):
        self.tick = tick
        self.start = start
        self.future = None
        self.response = None
        self.held = 0
        self._queue = None

    def __call__(self, tick, data, forward):
        if self._queue is not None:
            self.held += 1
            self._queue.append((data, forward))
            return
        if tick != self.tick or self.future is not None:
            forward(data)
            return
        self.held += 1
        self._queue = [(data, forward)]
        self.future = self.start()
        self.future.add_done_callback(self._release)

    def _release(self, future):
        self.response = future.result()
        queue, self._queue = self._queue, None
        for data, forward in queue:
            forward(data)


class Received(NamedTuple):
    """One sample the plant received on servo_command, decoded (None fields: malformed bytes)."""
    mode: int
    measurement_tick: int
    delta: tuple
    plant_tick: int              # the plant's control tick when it arrived
    applied: bool                # the plant integrated a tick with it


class CommandLog:
    """The last rule of the plant's servo_command tap: every sample the plant got, as a `Received`."""

    def __init__(self, plant):
        self.plant = plant
        self.received = []

    def __call__(self, tick, data, forward):
        loop = self.plant.loop
        before = loop.control_tick
        try:
            msg = decode_command(data)
        except WireFormatError:
            msg = None
        forward(data)
        if msg is None:
            self.received.append(Received(None, None, None, before, False))
        else:
            self.received.append(Received(msg.mode, msg.measurement_tick,
                                          (msg.delta_lon, msg.delta_lat, msg.delta_ped),
                                          before, loop.control_tick != before))

    def applied(self):
        return [r for r in self.received if r.applied]

    def not_applied(self):
        return [r for r in self.received if not r.applied]


class Rig:
    """What `inject` works with: the stack, its taps (`tap(node, topic)`, one per subscription), the
    plant's `commands` (CommandLog) and `published` (the tick of every state the plant published, in
    order: a retransmit repeats its tick), and `publication_listeners` (called with the tick after each
    plant publication: an action at a tick's retransmit)."""

    def __init__(self, stack):
        self.stack = stack
        self.scenario = stack.scenario
        self.tick_ns = period_ns(stack.scenario)
        self._taps = {}
        self.commands = CommandLog(stack.plant)
        self.tap(stack.plant, 'servo_command').add(self.commands)
        self.published = []
        self.publication_listeners = []

    def tap(self, node, topic):
        """The Tap of `node`'s subscription on `topic` (made at the first call)."""
        key = (node.get_name(), topic)
        if key not in self._taps:
            self._taps[key] = Tap(node, topic, self.tick_ns)
        return self._taps[key]

    def add(self, node, topic, rule):
        """`rule` on `node`'s `topic`, before the rules already there for the plant's commands (so that
        the CommandLog sees what the plant gets), after them for the other taps."""
        tap = self.tap(node, topic)
        if tap.rules and tap.rules[-1] is self.commands:
            tap.rules.insert(len(tap.rules) - 1, rule)
            return rule
        return tap.add(rule)

    def times_published(self, tick):
        return self.published.count(tick)

    def retransmitted(self):
        """{tick: times it was published again} for the ticks the plant retransmitted."""
        return repeats(self.published)

    def spin_until(self, predicate, timeout=10.0):
        """Spin the stack's executor until `predicate()` (set-up before the run: a service's discovery)."""
        deadline = time.monotonic() + timeout
        while not predicate():
            if time.monotonic() > deadline:
                return False
            self.stack.executor.spin_once(timeout_sec=0.01)
        return True


def repeats(ticks):
    """{tick: occurrences after its first} of the ticks that occur more than once in `ticks`."""
    seen = {}
    for tick in ticks:
        seen[tick] = seen.get(tick, 0) + 1
    return {tick: n - 1 for tick, n in seen.items() if n > 1}


class Flight(NamedTuple):
    """A lockstep run with faults: trajectory, the plant's received commands and publications, counters."""
    traj: Trajectory
    commands: list               # [Received]
    published: list              # ticks, in publication order
    retransmitted: dict          # {tick: retransmissions}
    counts: dict
    rig: Rig                     # its taps and rules keep their counters after the stack is closed


def counters(stack):
    """The four nodes' counters (flat dict), for exact assertions."""
    plant, ctl, noise = stack.plant.loop, stack.controller.loop, stack.noise
    verifier = plant.verifier
    return {
        'plant_ticks': plant.control_tick, 'done': plant.done, 'crashed': plant.crashed,
        'retransmits': plant.driver.retransmits, 'stale_commands': plant.stale_commands,
        'refused_commands': plant.refused_commands, 'malformed_commands': plant.malformed_commands,
        'unauthenticated_commands': dict(verifier.refused) if verifier else None,
        'held_command': tuple(plant.command),
        'refused_inputs': dict(ctl.refused_inputs), 'law_steps': ctl.ticks, 'neutral_commands': ctl.neutral_commands,
        'lifecycle': ctl.lifecycle, 'failsafe': ctl.failsafe, 'in_force': tuple(ctl.in_force),
        'noise_forwarded': noise.loop.forwarded, 'noise_dropped': noise.loop.dropped,
        'noise_refused': noise.loop.refused_inputs, 'noise_malformed': noise.loop.malformed_inputs,
        'references_published': stack.reference.published,
    }


def fly(scenario, domain_id, inject=None, wall_timeout=60.0, executor='events', extra_nodes=(),
        command_key_file=None):
    """One lockstep run of `scenario` with faults. `inject(rig)` installs them before the plant starts;
    the run ends when the plant has simulated the duration (or crashed), or at `wall_timeout` (a fault
    that keeps the loop from completing: `counts['done']` false). `executor`:
    'events' (the harness's default) or 'single'. The trajectory is the same with either, but not every
    count: the events executor hands the controller the reference of a tick before its measurement (the
    plant publishes /clock first), the single-threaded one the measurement first, so a repeated
    measurement before the step finds no answer to send again there. `extra_nodes`: factories of more
    nodes in the stack's context (a service client). `command_key_file`: as the harness's Stack (None, a
    key for the run; '' every stream unauthenticated, so that a sample the rules change reaches the
    readers' input checks instead of being refused as forged). Returns a Flight; its trajectory is cut to
    the ticks the plant applied, as run_stack cuts it."""
    with Stack(scenario, 'lockstep', executor, domain_id, scenario.duration, extra_nodes,
               command_key_file) as stack:
        rig = Rig(stack)
        collector = TrajectoryCollector(stack, scenario.control_ticks + 1)

        def on_publication(msg):
            rig.published.append(msg.tick)
            for listener in rig.publication_listeners:
                listener(msg.tick)
        stack.plant.state_listeners.append(on_publication)
        if inject is not None:
            inject(rig)
        started = time.perf_counter()
        stack.spin_until_done(wall_timeout)      # the harness's start (graph matched, tick 0) and spin
        wall = time.perf_counter() - started
        counts = counters(stack)
        counts['wall_s'] = wall
        traj = collector.trajectory({'source': 'ros2-lockstep-faults', 'wall_time_s': wall})
    applied = counts['plant_ticks'] + (1 if counts['crashed'] else 0)
    if len(traj.t) > applied:
        # The controller also answers the newest published state, which the run did not apply.
        traj = traj.window(end=traj.t[applied - 1]) if applied else traj
    return Flight(traj, list(rig.commands.received), list(rig.published), rig.retransmitted(), counts, rig)


def differing_fields(a, b, rows=None):
    """The trajectory fields in which `a` and `b` are not identical (array_equal), each with the first
    differing row; [] when the two runs are the same bit for bit. `rows` (a count): only the first ones,
    else the whole runs, which must then be of one length."""
    out = []
    if rows is None and len(a.t) != len(b.t):
        return [('length', min(len(a.t), len(b.t)))]
    if rows is not None and min(len(a.t), len(b.t)) < rows:
        return [('length', min(len(a.t), len(b.t)))]
    for name in TRAJECTORY_FIELDS:
        x, y = getattr(a, name)[:rows], getattr(b, name)[:rows]
        if not np.array_equal(x, y):
            differing = np.nonzero(np.any((x != y).reshape(len(x), -1), axis=1))[0]
            out.append((name, int(differing[0])))
    return out


def max_difference(a, b, fields=('eta', 'eta_dot', 'eta_r', 'delta', 'eta_measured', 'eta_dot_measured'),
                   rows=slice(None)):
    """max |a - b| over `fields` (and `rows`) of two trajectories of one length."""
    assert len(a.t) == len(b.t), (len(a.t), len(b.t))
    return max(float(np.max(np.abs(getattr(a, n)[rows] - getattr(b, n)[rows]), initial=0.0)) for n in fields)


# ----- the offline counterpart -----

def reset_to_previous(controller, previous):
    """An edit: `~/reset` at this tick, the law restarting from the command in force (the previous one)."""
    controller.reset(previous)


def reset_to(hold):
    """An edit: a reset whose first command equals `hold` (activation from a neutral command in force)."""
    return lambda controller, previous: controller.reset(hold)


def change_gains(**changes):
    """An edit: the gains `changes` (k, beta, alpha, d) take effect, bumpless, at this tick."""
    return lambda controller, previous: controller.set_gains(controller.gains.replace(**changes))


def run_offline_with(scenario, edits=None):
    """run_offline of `scenario` with `edits` {tick: edit(controller, previous command)} applied to the law
    just before it steps at that tick (the previous command: zeros at tick 0). Returns a Trajectory."""
    edits = edits or {}
    controller = RiseController(scenario.gains, scenario.control_period)
    previous = [np.zeros(3)]

    def rise(k, t, eta_m, eta_dot_m, eta_r, eta_r_dot):
        if k in edits:
            edits[k](controller, previous[0])
        previous[0] = controller.step(t, eta_m, eta_dot_m, eta_r, eta_r_dot).delta
        return previous[0]

    run = closed_loop(scenario, rise)
    return Trajectory(t=np.arange(run.count) / scenario.control_rate, eta=run.eta, eta_dot=run.eta_dot,
                      eta_r=run.eta_r, delta=run.delta, eta_measured=run.eta_m, eta_dot_measured=run.eta_dot_m,
                      divergence_time=run.divergence_time, meta={'source': 'offline', 'edits': sorted(edits)})


# ----- crafted samples -----

def nan_measurement(data):
    """The serialized AttitudeState `data` with a NaN pitch angle (stamp and tick kept)."""
    sample = wire.decode_state(data)
    sample.eta[1] = float('nan')
    return wire.encode_state(sample)


def nan_reference(data):
    """The serialized AttitudeReference `data` with a NaN roll rate (stamp kept)."""
    sample = wire.decode_reference(data)
    sample.eta_r_dot[0] = float('nan')
    return wire.encode_reference(sample)


def nan_command(data):
    """The serialized ServoCommand `data` with a NaN delta_lat (stamp, tick and signature kept)."""
    sample = wire.decode_command(data)
    sample.delta_lat = float('nan')
    return wire.encode_command(sample)


def restamped_state(data, tick, tick_ns, **fields):
    """The serialized AttitudeState `data` stamped (and ticked) `tick`, with `fields` (eta, status, ...)
    replaced."""
    sample = wire.decode_state(data)
    sample.header.stamp.sec, sample.header.stamp.nanosec = divmod(tick * tick_ns, NS_PER_S)
    sample.tick = tick
    for name, value in fields.items():
        setattr(sample, name, value)
    return wire.encode_state(sample)


def restamped_reference(data, tick, tick_ns, jump=(0.0, 0.0, 0.0)):
    """The serialized AttitudeReference `data` stamped `tick`, its eta_r moved by `jump` rad."""
    sample = wire.decode_reference(data)
    values = (np.asarray(sample.eta_r) + jump).tolist() + list(sample.eta_r_dot) + list(sample.eta_r_ddot)
    return wire.reference_bytes(sample.header.frame_id, tick * tick_ns, values)


def truncated(data, length=40):
    """The first `length` bytes of a sample: too short to be its message (malformed)."""
    return data[:length]


def unknown_encapsulation(data):
    """The sample with an encapsulation identifier no CDR writer uses (malformed)."""
    return b'\x01\x00\x00\x00' + data[4:]


def neutral_filter_of(commands, period, time_constant=0.5):
    """The controller's default neutral command (hold_filtered) after the active `commands` (rows of 3),
    each held `period` s, replayed through heli_control.neutral.NeutralCommand."""
    from heli_control.neutral import NeutralCommand
    neutral = NeutralCommand('hold_filtered', time_constant=time_constant)
    for row in commands:
        neutral.observe(tuple(float(v) for v in row), period)
    return tuple(neutral.value().tolist())
