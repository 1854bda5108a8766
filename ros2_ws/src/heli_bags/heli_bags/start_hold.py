"""When a recorder of a lockstep stack subscribes to true_state (its parameter true_state_last). No ROS import.

A lockstep plant sends tick 0 once true_state has the subscribers it waits for (lockstep_start_subscribers),
the recorder among them. Samples reach a subscription only once its own side of the match with the
publisher is complete, which for the recorder's other streams can come after tick 0 on a loaded machine.
So the recorder holds true_state back until it has matched a publisher of each other stream it records
(any one law's internals will do), or for HOLD_LIMIT_S at most.
"""

HOLD_LIMIT_S = 30.0


class TrueStateHold:
    """`streams`: the resolved names of the other streams recorded; `laws`: those of them that are a law's
    internals (one of which is published); `since`: the start of the hold (monotonic seconds)."""

    def __init__(self, streams, laws, since):
        self.streams, self.laws, self.since = set(streams), set(laws) & set(streams), since

    def missing(self, matched):
        """What the recorder still waits for, given {stream: a publisher matched}."""
        waiting = sorted(n for n in self.streams - self.laws if not matched.get(n))
        if self.laws and not any(matched.get(n) for n in self.laws):
            waiting.append("a law's internals")
        return waiting

    def release(self, matched, now):
        """None while holding; else the list of what was still missing when the hold ended ([]: nothing)."""
        waiting = self.missing(matched)
        if waiting and now - self.since <= HOLD_LIMIT_S:
            return None
        return waiting
