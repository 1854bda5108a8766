"""A transport delay of a whole number of control ticks between the controller's command and the plant.
No ROS import.

`DelayLine(n, initial)` returns, for each command pushed at tick k, the command pushed at tick k - n;
for the first n ticks it returns `initial` (the neutral servo position the plant holds before any
command). n = 0 passes every command straight through. The plant node and the offline simulation both
push exactly one command per control tick through one of these, so the two stay equal in lockstep.
"""

from collections import deque


class DelayLine:
    def __init__(self, ticks, initial=(0.0, 0.0, 0.0)):
        if isinstance(ticks, bool) or not isinstance(ticks, int) or ticks < 0:
            raise ValueError(f'delay ticks: expected a whole number >= 0, got {ticks!r}')
        self.ticks = ticks
        self.initial = tuple(float(v) for v in initial)
        self._queue = deque()

    def push(self, command):
        """Enter the command of this tick; returns the command to apply in this tick."""
        command = tuple(map(float, command))
        if self.ticks == 0:
            return command
        self._queue.append(command)
        if len(self._queue) > self.ticks:
            return self._queue.popleft()
        return self.initial

    def __len__(self):
        """Commands entered and not yet returned."""
        return len(self._queue)

    def reset(self):
        self._queue.clear()
