"""When the controller steps its law, in each timing mode. No ROS import; times are integer nanoseconds.

lockstep (`LockstepPairing`): the command for plant tick k needs the measurement of tick k and the
reference stamped with the same time; whichever comes second triggers the step, each tick is answered
once, and a retransmitted tick is answered again with the same command (never a new step: the law's
integrators would count the tick twice).

realtime (`RealtimeSchedule`): the law steps on each new measurement's arrival, as a flight
controller's attitude loop runs on its sensor's updates. A measurement stream faster than the control
rate is decimated onto a grid of the control period (the integrators assume that period); control
periods without a measurement are counted as missed ticks. A measurement older than `max_lag_ns` when
it arrives means a backlog (the machine stalled a process, and the executor now hands over the queued
samples one callback each): it is not stepped on at once but held as pending, and each newer backlog
sample replaces it (the replaced ones are counted as skipped). The caller's watchdog tick steps on the
pending sample, unless the samples are still catching up since the previous tick (each younger than
the one it replaces by more than a quarter period, or older than twice `max_lag_ns`): then the queue is
still being delivered and the tick waits, for at most `max_lag_ns` worth of ticks (a
SingleThreadedExecutor runs a due timer between two takes of one subscription, so one tick is not
enough; the bound keeps a deep, steady lag from silencing the controller). A backlog thus costs one
step on its newest sample (one more per ten ticks the executor interleaves with its delivery) instead
of a late step on each in turn (a step and its publications cost about ten times a take); a stream lagging
steadily by less than twice the limit is stepped on at each tick, on its newest sample; a fresh
measurement ends the backlog and is stepped on at once.

A realtime plant holds its initial state, and publishes it as tick 0 (`HELD_STATE_TICK`), until its
start gate opens (heli_sim.closed_loop.StartGate): the controller must answer those states promptly, but
integrating against a reference that moves while the state cannot would wind the law up (Pi after a
2.6 s hold commanded 6.6 / -2.9 / -8.8 servo units against a hover trim of -0.31 / -0.08 / -2.40, and
the plant crashed 0.3 s into its integration). `restarts_t0(tick)` says which measurements restart t0
(the law's command stays the one in force); the plant's first integrated tick then finds the law at the
newest held state's t0, as offline at t = 0.
"""

from collections import OrderedDict

HELD_STATE_TICK = 0


def restarts_t0(measurement_tick):
    """True for a measurement of a plant that holds its initial state: the law's t0 moves to it."""
    return measurement_tick == HELD_STATE_TICK


class LockstepPairing:
    """Pairs the newest measurement with the reference of the same stamp; remembers the answer."""

    def __init__(self, keep_references=16):
        self.keep_references = keep_references
        self._references = OrderedDict()    # stamp -> reference, the few newest
        self._measurement = None            # (key, measurement) of the newest accepted measurement
        self._answered_key = None
        self._answer = None

    def reset(self):
        """Forget the answer (activation): the newest pair is stepped on again."""
        self._answered_key = self._answer = None

    def add_reference(self, stamp_ns, reference):
        refs = self._references
        refs[stamp_ns] = reference
        if len(refs) > self.keep_references:
            refs.popitem(last=False)

    def add_measurement(self, tick, stamp_ns, measurement):
        self._measurement = ((tick, stamp_ns), measurement)

    def due(self):
        """(stamp, measurement, reference) to step on, or None (no pair yet, or already answered)."""
        entry = self._measurement
        if entry is None:
            return None
        key, measurement = entry
        if key == self._answered_key:
            return None
        reference = self._references.get(key[1])
        if reference is None:
            return None
        return key[1], measurement, reference

    def answered(self, command):
        """The step on the pair `due()` gave produced `command`."""
        self._answered_key = self._measurement[0]
        self._answer = command

    def repeat(self):
        """The command already sent for the newest measurement's tick (to send again on its retransmit),
        or None if that tick has not been answered."""
        entry = self._measurement
        if entry is not None and entry[0] == self._answered_key:
            return self._answer
        return None


class RealtimeSchedule:
    """Decides, per accepted measurement, whether the law steps on it.

    `period_ns`: the control period; `max_lag_ns`: the largest age (arrival time minus stamp) of a
    measurement stepped on at its arrival. Counters: `decimated` (measurements inside a control
    period), `skipped_behind` (backlog measurements replaced by a newer one), `missed_ticks` (control
    periods between two steps without a measurement).
    """

    def __init__(self, period_ns, max_lag_ns):
        self.period_ns = int(period_ns)
        self.max_lag_ns = max_lag_ns
        self.decimated = 0
        self.skipped_behind = 0
        self.missed_ticks = 0
        self._next_due_ns = None            # measurement stamp from which the next step is due
        self._stepped_ns = None             # stamp of the newest measurement stepped on
        self.pending_ns = None              # stamp of a backlog measurement held for the watchdog tick
        self._backlog_age = None            # age on arrival of the newest backlog sample, ns
        self._replaced = False              # a catching-up sample became pending since the previous tick
        self._deferred = 0                  # ticks the pending step has waited

    def restart(self):
        """The grid restarts at the next measurement (activation, recovery from the failsafe)."""
        self._next_due_ns = self._stepped_ns = self.pending_ns = self._backlog_age = None
        self._replaced, self._deferred = False, 0

    def offer(self, stamp_ns, received_ns):
        """A new accepted measurement: True if it is fresh (the caller asks `due` whether to step on it
        now), False if it is a backlog sample, now pending (see `take_pending`)."""
        age = received_ns - stamp_ns
        if self.pending_ns is not None:
            self.skipped_behind += 1        # the pending one is replaced: by this one, or by a fresh one
            self.pending_ns = None
        if age > self.max_lag_ns:
            last = self._backlog_age
            catching_up = last is None or last - age > self.period_ns // 4 or age > 2 * self.max_lag_ns
            self.pending_ns, self._backlog_age = stamp_ns, age
            self._replaced = self._replaced or catching_up
            return False
        self._backlog_age = None
        return True

    def take_pending(self):
        """At the caller's watchdog tick: the stamp of the pending backlog measurement, or None (none
        pending, or the samples were still catching up since the previous tick: the queue is still
        being delivered, for at most max_lag_ns worth of ticks)."""
        if self.pending_ns is None:
            self._replaced, self._deferred = False, 0
            return None
        if self._replaced and self._deferred < max(1, self.max_lag_ns // self.period_ns):
            self._replaced = False
            self._deferred += 1
            return None
        stamp, self.pending_ns = self.pending_ns, None
        self._replaced, self._deferred = False, 0
        return stamp

    def due(self, stamp_ns):
        """True if the law steps on the measurement stamped `stamp_ns` (onto the control grid)."""
        period = self.period_ns
        next_due = self._next_due_ns
        if next_due is not None:
            # A quarter period of slack takes a sensor's stamp jitter; on a faster stream it decimates.
            if stamp_ns < next_due - period // 4:
                self.decimated += 1
                return False
            # On schedule the grid goes on; after a gap (lost measurements) it restarts from this one.
            self._next_due_ns = next_due + period if stamp_ns - next_due < period else stamp_ns + period
        else:
            self._next_due_ns = stamp_ns + period
        if self._stepped_ns is not None:
            self.missed_ticks += max(0, round((stamp_ns - self._stepped_ns) / period) - 1)
        self._stepped_ns = stamp_ns
        return True
