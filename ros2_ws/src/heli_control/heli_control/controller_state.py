"""The controller node's internals message after each step of the law: the message its law registers
(heli_control.laws.law.Law.state_type on Law.state_topic: rise_state for the RISE law).

The message goes out while someone subscribes to it (a recorder, a tool): with nobody matched, its
publication (the largest message of the loop) would cost time for nothing. The count is DDS's matched
subscriptions, remote ones included, read at every step, so a subscriber gets every step from its match
on. It goes out serialized (heli_runtime.wire); `taps` (in-process observers of the serialized message,
the one-process live server) get the same bytes, published or not. The message object is filled only for
in-process `listeners`, and refilled in place at every step (a listener that keeps it past the call must
copy it).

Each field after header, tick and t0 is a float64[3] named after one of the law's internals (its
controller's `internals()`) or one of its gains (`gains.describe()`): the message is filled by name, the
same way for every law.
"""

import importlib

import numpy as np

from heli_runtime.timeutil import NS_PER_S, from_msg, set_stamp
from heli_runtime.wire import controller_state_bytes, state_field_names


def message_class(type_name):
    """The generated class of `type_name` ('heli_msgs/msg/RiseControllerState')."""
    package, _, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.msg'), name)


class ControllerStatePublisher:
    def __init__(self, publisher, frame_id, law):
        """`law`: the registered law (heli_control.laws.law.Law) whose message `publisher` sends."""
        self.publisher = publisher
        self.frame_id = frame_id
        self.type_name = law.state_type
        self.fields = state_field_names(law.state_type)
        self.gain_fields = tuple(name for name in self.fields if name not in law.internals)
        self.listeners = []                 # called with (command, state message, measurement, reference)
        self.taps = []                      # called with the serialized message
        self._state = message_class(law.state_type)()
        self._state.header.frame_id = frame_id
        self._state_gains = None            # the gains object whose values _state holds
        self._rows_gains = None             # the gains object whose rows _gain_rows holds
        self._gain_rows = {}

    def _rows(self, gains):
        """{field: array of 3} of the gains' fields (made again only when the gains object changes: one is
        immutable)."""
        if gains is not self._rows_gains:
            described = gains.describe()
            self._gain_rows = {name: np.asarray(described[name], dtype=float) for name in self.gain_fields}
            self._rows_gains = gains
        return self._gain_rows

    def publish(self, command, law, stepped_on):
        """After the step that gave `command`: the law's internals, on `stepped_on` (measurement, reference)."""
        subscribed = self.publisher.get_subscription_count() > 0
        if not (subscribed or self.taps or self.listeners):
            return
        stamp_ns = from_msg(command.header.stamp)
        internals = law.internals()
        gains = law.gains
        rows = self._rows(gains)
        t0_ns = int(round(law.t0 * NS_PER_S))
        if subscribed or self.taps:
            values = np.concatenate([internals[name] if name in internals else rows[name]
                                     for name in self.fields]).tolist()
            data = controller_state_bytes(self.frame_id, stamp_ns, law.tick - 1, t0_ns, values, self.type_name)
            if subscribed:
                self.publisher.publish(data)
            for tap in self.taps:
                tap(data)
        if self.listeners:
            state = self._state
            set_stamp(state.header.stamp, stamp_ns)
            state.tick = law.tick - 1
            set_stamp(state.t0, t0_ns)
            # Written into the message's own float64[3] arrays (a setter would make a new array each).
            for name, row in internals.items():
                getattr(state, name)[:] = row
            if gains is not self._state_gains:  # copied into the message on change only
                for name in self.gain_fields:
                    setattr(state, name, rows[name])
                self._state_gains = gains
            meas, ref = stepped_on
            for listener in self.listeners:
                listener(command, state, meas, ref)
