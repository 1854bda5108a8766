"""Progress of a long run on a terminal, drawn by tqdm: simulated time against the duration, speed, time
left. No ROS import.

`./heli run` flies 100 simulated seconds in 30-70 s of wall time. On a terminal (stderr a TTY) it shows
one bar on stderr,

    sim 42.0 / 100.0 s  42%|████▏     | 2.10x real time, 00:28 left

redrawn at every report of the run (the harness reports every 0.5 s of wall time, and once more at the
end), and left on the terminal when the run ends, with the run's average speed and `done` (or `stopped`,
for a run that ended before its duration: a diverged flight). In a pipe or a file (stderr not a
terminal), or with `--quiet`, nothing is written.
"""

import sys

from tqdm import tqdm

BAR_FORMAT = 'sim {n:.1f} / {total:.1f} s {percentage:3.0f}%|{bar}| {speed}'
# The end of a run counts as done within the resolution shown (0.1 s): a realtime run stops on the wall
# clock, a tick or so short of its simulated duration.
DONE_WITHIN_S = 0.05
# The bar is drawn from the first report on, not when it is made: the stack's set-up logs (the recorder's
# INFO line) would otherwise land on the bar's line. Any delay shorter than a set-up does; tqdm's delay
# counts from the bar's creation, so the speed and the time left still include the set-up.
FIRST_DRAW_DELAY_S = 1e-6


def speed_text(sim_s, total_s, rate, ended=False):
    """What follows the bar: the speed (simulated seconds per wall second, `rate`; None before it is known)
    and the time left, or how the run ended."""
    if sim_s >= total_s - DONE_WITHIN_S:
        state = 'done'
    elif ended:
        state = 'stopped'
    elif rate:
        state = f'{tqdm.format_interval((total_s - sim_s) / rate)} left'
    else:
        return 'starting'
    return f'{rate:.2f}x real time, {state}' if rate else state


def format_progress(sim_s, total_s, wall_s, ended=False, ncols=None):
    """The progress text after `wall_s` s of wall time that simulated `sim_s` of `total_s` s at a steady
    speed, `ncols` characters wide (None: a bar of 10 characters); as the live bar draws it."""
    rate = sim_s / wall_s if wall_s > 0 else None
    return tqdm.format_meter(sim_s, total_s, wall_s, ncols=ncols, bar_format=BAR_FORMAT, rate=rate,
                             speed=speed_text(sim_s, total_s, rate, ended))


class _SimTimeBar(tqdm):
    """tqdm counting simulated seconds, with the speed and the time left of `speed_text`."""

    # No monitor thread in the process that flies the stack: it only adjusts how often a bar redraws, and
    # this one redraws at every report of the run.
    monitor_interval = 0
    ended = False

    def _no_unknown_size(self):
        """A terminal that reports no size (a new pseudo-terminal) gives tqdm -1 columns and rows, with
        which it draws nothing: no limits instead (a bar of 10 characters, the line untrimmed)."""
        if self.ncols is not None and self.ncols <= 0:
            self.ncols = None
        if self.nrows is not None and self.nrows <= 0:
            self.nrows = None

    @property
    def format_dict(self):
        d = super().format_dict      # reads the terminal's size again
        self._no_unknown_size()
        d['ncols'] = self.ncols
        rate = d['rate']             # smoothed over the recent reports; None before the first or at the end
        if rate is None and d['elapsed']:
            rate = (d['n'] - d['initial']) / d['elapsed']    # the average over the whole run
        d['speed'] = speed_text(d['n'], d['total'], rate, self.ended)
        return d

    def display(self, msg=None, pos=None):
        self._no_unknown_size()
        return super().display(msg, pos)


class ProgressLine:
    """The progress bar of a run of `total_s` simulated seconds on `stream` (default stderr), drawn only
    when the stream is a terminal and not `quiet`. `update(sim_s)` at every report, `finish()` at the end
    (the bar stays, with the final state)."""

    def __init__(self, total_s, stream=None, quiet=False):
        stream = sys.stderr if stream is None else stream
        self.total_s = float(total_s)
        isatty = getattr(stream, 'isatty', None)
        self.enabled = not quiet and bool(isatty and isatty())
        self._bar = None
        if self.enabled:
            # mininterval and miniters 0: every report is drawn (the caller sets the pace).
            self._bar = _SimTimeBar(total=self.total_s, file=stream, bar_format=BAR_FORMAT, dynamic_ncols=True,
                                    mininterval=0, miniters=0, delay=FIRST_DRAW_DELAY_S, leave=True)

    def update(self, sim_s):
        if self._bar is not None:
            self._bar.update(sim_s - self._bar.n)

    def finish(self):
        """Draw the final state (average speed, done or stopped) and end the line. Idempotent."""
        if self._bar is not None:
            self._bar.ended = True
            self._bar.close()
            self._bar = None
