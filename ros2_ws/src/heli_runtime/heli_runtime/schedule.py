"""Real-time ticks on a fixed grid, for the timer-driven publishers (plant state, reference).

A ROS timer whose callback comes late skips the periods it missed, so a stream driven by "one message per
callback" loses rate whenever the machine is busy (measured here: 440-470 Hz of a declared 500 on two
shared cores). A TickSchedule instead says which grid ticks came due since the previous call; the caller
publishes each of them, stamped `origin + k * period`, so the stream keeps its rate and its stamps stay
exact whatever the callback jitter. A backlog longer than `max_backlog` ticks (a stall) is not replayed:
the grid's origin moves on by the skipped ticks, counted in `overruns` / `skipped`, and tick indices stay
contiguous.

No ROS import: the clock is the caller's (integer nanoseconds).
"""


class TickSchedule:
    def __init__(self, period_ns, max_backlog):
        if period_ns <= 0:
            raise ValueError(f'period_ns must be > 0, got {period_ns!r}')
        if max_backlog < 1:
            raise ValueError(f'max_backlog must be >= 1, got {max_backlog!r}')
        self.period_ns = int(period_ns)
        self.max_backlog = int(max_backlog)
        self.origin_ns = None     # time of tick 0
        self.next_tick = 0        # the first tick not yet handed out
        self.overruns = 0         # calls that found a backlog beyond max_backlog
        self.skipped = 0          # ticks dropped by those calls

    @property
    def started(self):
        return self.origin_ns is not None

    def start(self, origin_ns, next_tick=0):
        """Tick k is due at origin_ns + k * period; ticks before `next_tick` count as handed out."""
        self.origin_ns = int(origin_ns)
        self.next_tick = int(next_tick)

    def start_on_timer(self, next_call_ns, next_tick, lead_ns=0):
        """Start the grid on the phase of the timer that calls `due`: tick `next_tick` is due `lead_ns`
        before the timer's next scheduled call (`next_call_ns`, rclpy's Timer.time_until_next_call() plus
        now), and so is every later tick before its call. A timer is never called before its scheduled
        time, only late, so each call finds exactly its own tick due, stamped with the call's scheduled
        time. Started from the reading of the clock inside a call instead (`start(now - ...)`), the grid
        would carry that call's lateness: every later call that is more punctual than the first comes
        before its tick's grid time and publishes the previous tick, one period old."""
        self.start(int(next_call_ns) - int(lead_ns) - int(next_tick) * self.period_ns, next_tick)

    def due(self, now_ns):
        """The ticks due at `now_ns` not handed out yet, oldest first (a range, maybe empty). The first
        call of an unstarted schedule starts it with tick 0 at now_ns."""
        if self.origin_ns is None:
            self.start(now_ns)
        newest = (int(now_ns) - self.origin_ns) // self.period_ns
        backlog = newest - self.next_tick + 1
        if backlog <= 0:
            return range(0)
        if backlog > self.max_backlog:
            skip = backlog - self.max_backlog
            self.overruns += 1
            self.skipped += skip
            self.origin_ns += skip * self.period_ns
            newest -= skip
        ticks = range(self.next_tick, newest + 1)
        self.next_tick = newest + 1
        return ticks

    def stamp_ns(self, tick):
        return self.origin_ns + tick * self.period_ns
