"""Checks of the controller's inputs before the law sees them. No ROS import.

A measurement or a reference is refused, counted per kind and reported through `on_refuse(kind, text)`
when it

- has a non-finite field (`non_finite`),
- is stamped before the newest accepted one of its stream (`out_of_order`),
- carries the stamp of the newest accepted one (`duplicate`; in lockstep this is the plant's
  retransmit of a tick and is handed back as `REPEAT` instead, not counted),
- is a reference further from the second-order prediction from the previous accepted one than
  `jump_limit` [rad, rad/s] (`reference_jump`): a C^3 reference sampled at the control rate stays
  orders of magnitude below the limit, a jump means a fault upstream,
- is a measurement of a crashed plant (`crashed`): the plant stopped integrating, there is no
  helicopter left to control,
- cannot be read as a message of its type (`malformed`, `malformed(what, text)`).

Stamps are integer nanoseconds; the vectors are 3 values each (numpy arrays, lists or tuples). The accepted
stamp is returned, so the caller's hot path is one call. A numpy array is read by index or converted to a
list of floats once (an iteration over it, or arithmetic on its elements, costs several times as much).
"""

from math import isfinite

import numpy as np

REFUSAL_KINDS = ('non_finite', 'out_of_order', 'duplicate', 'reference_jump', 'crashed', 'malformed')
REPEAT = 'repeat'


class InputChecker:
    """The newest accepted stamp of each stream, the previous reference (for the jump check) and the
    refusal counts. `repeats_allowed`: a stamp equal to the newest is a lockstep retransmit (REPEAT),
    not a duplicate."""

    def __init__(self, repeats_allowed, jump_limit, jump_window_s, on_refuse=None):
        self.repeats_allowed = repeats_allowed
        self.jump_limit = jump_limit          # rad (angle) and rad/s (rate)
        self.jump_window_s = jump_window_s    # beyond this gap between references the check is skipped
        self.on_refuse = on_refuse
        self.refused = {kind: 0 for kind in REFUSAL_KINDS}
        self.measurement_ns = None
        self.reference_ns = None
        self._reference = None                # (eta_r, eta_r_dot, eta_r_ddot) of the newest accepted one

    def measurement(self, stamp_ns, eta, eta_dot, crashed=False, tick=None):
        """The stamp if the measurement is accepted, REPEAT for a lockstep retransmit, else None."""
        if crashed:
            return self._refuse('crashed', f'dropped a measurement of a crashed plant (tick {tick})')
        finite = (isfinite(eta[0]) and isfinite(eta[1]) and isfinite(eta[2]) and isfinite(eta_dot[0])
                  and isfinite(eta_dot[1]) and isfinite(eta_dot[2]))
        verdict = self._stamp(stamp_ns, finite, self.measurement_ns, 'measurement')
        if verdict is not None and verdict is not REPEAT:
            self.measurement_ns = stamp_ns
        return verdict

    def reference(self, stamp_ns, eta_r, eta_r_dot, eta_r_ddot, check_jump=True):
        """The stamp if the reference is accepted, REPEAT for a lockstep retransmit, else None.
        `check_jump` False (the caller's failsafe, after which any jump is expected) skips the jump test."""
        values = (_floats(eta_r), _floats(eta_r_dot), _floats(eta_r_ddot))
        finite = all(map(isfinite, values[0] + values[1] + values[2]))
        verdict = self._stamp(stamp_ns, finite, self.reference_ns, 'reference')
        if verdict is None or verdict is REPEAT:
            return verdict
        if check_jump and self._reference is not None and self._jumps(
                values[0], values[1], (stamp_ns - self.reference_ns) * 1e-9):
            return None
        self.reference_ns = stamp_ns
        self._reference = values
        return stamp_ns

    def _stamp(self, ns, finite, last_ns, what):
        if not finite:
            return self._refuse('non_finite', f'dropped a {what} with a non-finite field')
        if last_ns is not None and ns <= last_ns:
            if ns < last_ns:
                return self._refuse('out_of_order', f'dropped a {what} stamped {ns} ns, older than the newest '
                                    f'accepted {last_ns} ns')
            if self.repeats_allowed:
                return REPEAT
            return self._refuse('duplicate', f'dropped a {what} with the same stamp as the previous one ({ns} ns)')
        return ns

    def _jumps(self, eta_r, eta_r_dot, dt):
        """True (and counted) if the reference (lists of floats) departs from the Taylor prediction from the
        previous one by more than jump_limit. Over a gap longer than jump_window_s the check is skipped: the
        failsafe and its reset handle such a gap."""
        if dt > self.jump_window_s:
            return False
        limit = self.jump_limit
        prev_eta, prev_rate, prev_acc = self._reference
        for i in range(3):
            angle = prev_eta[i] + dt * prev_rate[i] + 0.5 * dt * dt * prev_acc[i]
            rate = prev_rate[i] + dt * prev_acc[i]
            if abs(eta_r[i] - angle) > limit or abs(eta_r_dot[i] - rate) > limit:
                self._refuse('reference_jump', f'dropped a reference that jumps on axis {i}: {eta_r[i]:.6g} rad '
                             f'against {angle:.6g} predicted, rate {eta_r_dot[i]:.6g} against {rate:.6g} rad/s '
                             f'(limit {limit:g})')
                return True
        return False

    def malformed(self, what, text):
        """Refuse a `what` ('measurement', 'reference') that could not be read; `text` says why."""
        self._refuse('malformed', f'dropped a {what} that is not a message of its type: {text}')

    def _refuse(self, kind, text):
        """Count and report a refusal; the caller returns its None."""
        self.refused[kind] += 1
        if self.on_refuse is not None:
            self.on_refuse(kind, f'{text} ({self.refused[kind]} {kind} so far)')


def _floats(vector):
    """The 3 values of `vector` as a list of Python floats."""
    if type(vector) is np.ndarray:
        return vector.tolist()
    return [float(v) for v in vector]
