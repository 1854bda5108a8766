"""The rise_controller node's internals message (rise_state) after each step of the law.

rise_state goes out while someone subscribes to it (a recorder, a tool): with nobody matched, its
publication (the largest message of the loop) would cost time for nothing. The count is DDS's matched
subscriptions, remote ones included, read at every step, so a subscriber gets every step from its match
on. It goes out serialized (heli_runtime.wire); the message object is filled only for in-process
listeners, and refilled in place at every step (a listener that keeps it past the call must copy it).
"""

import numpy as np

from heli_msgs.msg import RiseControllerState
from heli_runtime.timeutil import NS_PER_S, from_msg, set_stamp
from heli_runtime.wire import controller_state_bytes


class ControllerStatePublisher:
    def __init__(self, publisher, frame_id):
        self.publisher = publisher
        self.frame_id = frame_id
        self.listeners = []                 # called with (command, state message, measurement, reference)
        self._state = RiseControllerState()
        self._state.header.frame_id = frame_id
        self._state_gains = None            # the RiseGains whose values _state holds
        self._wire_gains = None             # the RiseGains whose values _wire_gain_values lists
        self._wire_gain_values = None

    def publish(self, command, law, stepped_on):
        """After the step that gave `command`: the law's internals, on `stepped_on` (measurement, reference)."""
        subscribed = self.publisher.get_subscription_count() > 0
        if not (subscribed or self.listeners):
            return
        stamp_ns = from_msg(command.header.stamp)
        e1, e2, e2_initial, integral_e2, pi, delta = law.internals()
        g = law.gains
        t0_ns = int(round(law.t0 * NS_PER_S))
        if subscribed:
            if g is not self._wire_gains:    # a RiseGains is immutable: its values are listed on change only
                self._wire_gains = g
                self._wire_gain_values = [float(v) for row in (g.d, g.k, g.beta, g.alpha) for v in row]
            values = np.concatenate((e1, e2, e2_initial, integral_e2, pi)).tolist()
            values += self._wire_gain_values
            values += delta.tolist()
            self.publisher.publish(controller_state_bytes(self.frame_id, stamp_ns, law.tick - 1, t0_ns, values))
        if self.listeners:
            state = self._state
            set_stamp(state.header.stamp, stamp_ns)
            state.tick = law.tick - 1
            set_stamp(state.t0, t0_ns)
            # Written into the message's own float64[3] arrays (a setter would make a new array each).
            state.e1[:], state.e2[:], state.e2_initial[:] = e1, e2, e2_initial
            state.integral_e2[:], state.pi[:], state.delta[:] = integral_e2, pi, delta
            if g is not self._state_gains:  # copied into the message on change only
                state.d, state.k, state.beta, state.alpha = g.d, g.k, g.beta, g.alpha
                self._state_gains = g
            meas, ref = stepped_on
            for listener in self.listeners:
                listener(command, state, meas, ref)
