"""The realtime plant's view of the loop it closes with the controller. No ROS import; stamps and ticks
are integers.

The loop tolerates little delay: with the paper's gains at 500 Hz, a command applied 5 control ticks
(10 ms) after the state it answers already diverges (docs/across_hosts.md), and at 100 Hz one tick does
(docs/realtime.md). A separate-process stack is at its weakest while it starts: the processes import,
discover each other and run their first callbacks at once on shared cores, so the first answers are late
or come in bursts, and the servos sit at whatever the controller commanded first, not yet at trim.

`StartGate`: the plant holds its initial state (publishing it every period) until the controller has
answered `required` held states in a row promptly: each answer's measurement is one of the two newest
states the plant published when the answer arrives, and no timer call finds both newest states
unanswered. Only then does integration begin, so it begins on a loop that keeps up. `required` 0
starts at the first active command.

`LoopDelay`: at each integrated tick, how many state periods old the held command's measurement is
(0: the command answers the state just before this tick, as in the offline simulation). The largest since
the previous report, and the ticks integrated with a command two or more periods old, are reported.
"""

from collections import deque


class StartGate:
    """When a realtime plant starts integrating; see the module docstring."""

    def __init__(self, required):
        if not (isinstance(required, int) and required >= 0):
            raise ValueError(f'realtime_start_answers: expected an integer >= 0, got {required!r}')
        self.required = required
        self.streak = 0                  # prompt answers in a row
        self.answers = 0                 # active commands received while holding
        self.late_answers = 0            # of those, answers to a state older than the two newest
        self.silent_calls = 0            # timer calls that found the two newest states unanswered
        self._published = deque(maxlen=2)   # stamps of the two newest held states
        self._answered = None            # measurement stamp of the newest prompt answer
        self._active_seen = False
        self.open = False

    def published(self, stamp_ns):
        """The plant published a held state stamped `stamp_ns` (once per timer call while holding). A call
        that comes after two published states without a prompt answer to either breaks the streak (after
        the first active command: before it the controller is not up, which is no fault of the loop)."""
        if self.open:
            return
        if self._active_seen and len(self._published) == 2 and self._answered not in self._published:
            self.silent_calls += 1
            self.streak = 0
        self._published.append(stamp_ns)

    def answered(self, measurement_stamp_ns):
        """An accepted active command carrying the stamp of the measurement it answers. True once the gate
        is open (integration may start)."""
        if self.open:
            return True
        self._active_seen = True
        self.answers += 1
        if measurement_stamp_ns in self._published:
            if measurement_stamp_ns != self._answered:
                self._answered = measurement_stamp_ns
                self.streak += 1
        else:
            self.late_answers += 1
            self.streak = 0
        self.open = self.streak >= self.required or self.required == 0
        return self.open

    def describe(self):
        """The holding state, for diagnostics."""
        return (f'{self.streak} of {self.required} prompt answers in a row ({self.answers} answers, '
                f'{self.late_answers} late, {self.silent_calls} periods without an answer)')


class LoopDelay:
    """Age of the applied command in state periods, per integrated tick."""

    def __init__(self):
        self.max_since_report = None
        self.late_ticks = 0              # ticks integrated with a command 2+ periods old (total)
        self.ticks = 0

    def integrated(self, tick, command_tick):
        """The plant integrates from state `tick` with the command that answered state `command_tick`."""
        delay = tick - command_tick
        self.ticks += 1
        if delay >= 2:
            self.late_ticks += 1
        if self.max_since_report is None or delay > self.max_since_report:
            self.max_since_report = delay
        return delay

    def report(self):
        """(largest delay since the previous report or None, late ticks total); starts a new report."""
        largest, self.max_since_report = self.max_since_report, None
        return largest, self.late_ticks
