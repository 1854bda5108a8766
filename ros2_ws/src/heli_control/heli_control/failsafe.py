"""The controller's realtime failsafe as a state machine. No ROS import; times are integer nanoseconds.

States: tracking, and failsafe (neutral servos every control tick). A watchdog call at the control
rate engages the failsafe when the newest accepted measurement or reference is older
than `timeout_ns` (and the controller has been active for that long); it then asks for a neutral
command on every call. An input not received at all since the start waits `start_timeout_ns` after
activation instead (default: `timeout_ns`): streams that start after the controller, as at a launch,
are no failure, and the law commands nothing until both inputs flow. A new measurement with a fresh
reference ends the failsafe: the caller resets the law (t0 at the recovery tick, the first command
equal to the neutral command in force), exactly as after a reset request.

A watchdog call that comes long after the previous one (more than max(5 periods, timeout / 2)) means
this process did not run meanwhile (the machine stalled it): the inputs that arrived during the stall
are still queued behind the call, so their age says nothing yet. The check is deferred by one call and
the stall counted (`own_stalls`).
"""

ENGAGE = 'engage'     # watchdog: the failsafe starts now (log why), send the neutral command
NEUTRAL = 'neutral'   # watchdog: in the failsafe, send the neutral command
STEP = 'step'         # new measurement: step the law
RECOVER = 'recover'   # new measurement: the failsafe ends, reset the law and step it


class Failsafe:
    INPUTS = ('measurement', 'reference')

    def __init__(self, period_ns, timeout_ns, start_timeout_ns=None):
        self.period_ns = int(period_ns)
        self.timeout_ns = timeout_ns
        self.start_timeout_ns = timeout_ns if start_timeout_ns is None else start_timeout_ns
        self.engaged = False
        self.own_stalls = 0
        self.received_ns = {name: None for name in self.INPUTS}   # arrival of the newest accepted input
        self._activated_ns = None
        self._watchdog_ns = None

    def activate(self, now_ns):
        """The controller starts commanding: no failsafe before `timeout_ns` has passed."""
        self.engaged = False
        self._activated_ns = now_ns

    def deactivate(self):
        self.engaged = False

    def received(self, name, now_ns):
        """An accepted `name` ('measurement' or 'reference') arrived at `now_ns`."""
        self.received_ns[name] = now_ns

    def on_measurement(self, now_ns):
        """What to do with a new accepted measurement: STEP, RECOVER (step after a reset), or None (the
        reference is stale: no step; the watchdog engages or holds the failsafe)."""
        self.received_ns['measurement'] = now_ns
        reference_ns = self.received_ns['reference']
        if reference_ns is None or now_ns - reference_ns > self.timeout_ns:
            return None
        if self.engaged:
            self.engaged = False
            return RECOVER
        return STEP

    def watchdog(self, now_ns):
        """Called at the control rate while active: ENGAGE, NEUTRAL or None (inputs fresh)."""
        previous, self._watchdog_ns = self._watchdog_ns, now_ns
        if self.engaged:
            return NEUTRAL
        if previous is not None and now_ns - previous > max(5 * self.period_ns, self.timeout_ns / 2):
            self.own_stalls += 1
            return None
        stale = self.stale(now_ns)
        # An input never received yet is waited for start_timeout after activation; a late one, timeout.
        grace = self.start_timeout_ns if None in stale.values() else self.timeout_ns
        if not stale or self._activated_ns is None or now_ns - self._activated_ns <= grace:
            return None
        self.engaged = True
        return ENGAGE

    def stale(self, now_ns):
        """{input: age in ns, or None if never received} of the inputs older than the timeout."""
        ages = {name: None if t is None else now_ns - t for name, t in self.received_ns.items()}
        return {name: age for name, age in ages.items() if age is None or age > self.timeout_ns}

    def describe_stale(self, now_ns):
        """Why the failsafe engaged, for the log: the stale inputs and their ages."""
        stale = self.stale(now_ns)
        limit = (f'start_timeout {self.start_timeout_ns * 1e-9:g} s' if None in stale.values()
                 else f'input_timeout {self.timeout_ns * 1e-9:g} s')
        return ', '.join(f'no accepted {name}' + ('' if age is None else f' for {age * 1e-9:.3f} s')
                         for name, age in stale.items()) + f' ({limit})'
