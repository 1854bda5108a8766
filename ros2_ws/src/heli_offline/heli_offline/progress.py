"""A progress line for long runs on a terminal: simulated time, speed, time left. No ROS import.

`./heli run` flies 100 simulated seconds in 30-70 s of wall time; on a terminal it rewrites one line on
stderr (`sim 42.0 / 100.0 s  2.10x real time  ETA 28 s`) about twice a second, and clears it at the end.
In a pipe or a file (stderr not a terminal), or with `--quiet`, it writes nothing.
"""

import sys
import time


def format_progress(sim_s, total_s, wall_s):
    """The progress text after `wall_s` s of wall time that simulated `sim_s` of `total_s` s."""
    speed = sim_s / wall_s if wall_s > 0 else 0.0
    if speed > 0 and total_s > sim_s:
        eta = f'ETA {(total_s - sim_s) / speed:.0f} s'
    elif total_s <= sim_s:
        eta = 'done'
    else:
        eta = 'ETA -'
    return f'sim {sim_s:.1f} / {total_s:.1f} s  {speed:.2f}x real time  {eta}'


class ProgressLine:
    """One self-overwriting line on `stream`, shown only when the stream is a terminal and not `quiet`."""

    def __init__(self, total_s, stream=None, quiet=False, clock=time.monotonic):
        self.stream = sys.stderr if stream is None else stream
        self.total_s = float(total_s)
        isatty = getattr(self.stream, 'isatty', None)
        self.enabled = not quiet and bool(isatty and isatty())
        self.clock = clock
        self.started = clock()
        self._width = 0

    def update(self, sim_s):
        if not self.enabled:
            return
        text = format_progress(sim_s, self.total_s, self.clock() - self.started)
        # Pad over what the previous, possibly longer, line left on the terminal.
        self.stream.write('\r' + text.ljust(self._width))
        self.stream.flush()
        self._width = len(text)

    def finish(self):
        """Clear the line, so that the report after it starts at column 0 on an empty line."""
        if self.enabled and self._width:
            self.stream.write('\r' + ' ' * self._width + '\r')
            self.stream.flush()
            self._width = 0
