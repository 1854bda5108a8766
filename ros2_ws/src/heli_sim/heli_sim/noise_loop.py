"""The sensor-noise node's decisions, without ROS: which true states become measurements, and when.

`NoiseLoop.on_true_state(sample, now_ns)` returns the serialized measurement to publish (heli_runtime.wire
bytes) or None:
- a retransmitted tick (the same tick and stamp as the previous true state, lockstep) gets the same
  measurement again, no new draw (a retransmit must not shift the noise stream), and a measurement dropped
  on purpose goes out then, as a lost DDS sample would on retransmission;
- a true state with a non-finite field is refused and counted, never forwarded (a measurement is made of a
  real state);
- with `drop_fraction` > 0 a new measurement is dropped with that probability (seeded: the link's loss),
  but never the plant's held initial state (tick 0), whose prompt answers a realtime plant's start gate
  waits for.
One draw of six numbers per new tick, in the order of heli_sim.noise.SensorNoise, so a lockstep run equals
the offline simulation. With a `signer` (heli_runtime.signing.Signer of AttitudeState) every measurement
that goes out is signed, a repeated one afresh: its bytes with a new timestamp and signature (its reader
refuses a signature timestamp it has accepted).
Whether a true state is authentic is decided before it gets here (heli_runtime.stream_auth.StreamGuard).
"""

import numpy as np

from heli_runtime.wire import StateSample, encode_state


class NoiseLoop:
    def __init__(self, noise, drop_fraction=0.0, drop_seed=0, warn=None, signer=None):
        self.noise = noise
        self.signer = signer
        self.drop_fraction = drop_fraction
        self._drop_rng = np.random.default_rng(drop_seed)
        self.warn = warn or (lambda kind, text: None)
        self._last = None            # (tick, stamp) key and bytes of the newest tick's measurement
        self.forwarded = 0
        self.forwarded_initial = 0   # of them, the plant's held initial state (tick 0), never dropped
        self.dropped = 0
        self.refused_inputs = 0      # non-finite true states
        self.malformed_inputs = 0    # samples that are not an AttitudeState
        self.received_ns = None      # arrival of the newest measured true state
        # One measurement sample, refilled for every new tick (the noise is added straight into its arrays).
        self._out = StateSample()
        self._out.eta, self._out.eta_dot = np.zeros(3), np.zeros(3)
        self._out.link_id = self._out.signature_timestamp = self._out.signature = 0

    def malformed(self, reason):
        self.malformed_inputs += 1
        self.warn('malformed', f'dropped a true state that is not a message of its type: {reason} '
                               f'({self.malformed_inputs} so far)')

    def on_true_state(self, msg, now_ns):
        stamp = msg.header.stamp
        key = (msg.tick, stamp.sec, stamp.nanosec)
        if self._last is not None and self._last[0] == key:
            if self.signer is None:
                return self._last[1]
            return self.signer.sign_encoded(self._last[1])
        out = self._out
        if not self.noise.measure_into(msg.eta, msg.eta_dot, out.eta, out.eta_dot):
            self.refused_inputs += 1
            self.warn('non_finite', f'dropped a non-finite true state ({self.refused_inputs} so far)')
            return None
        self.received_ns = now_ns
        out.header = msg.header
        out.tick = msg.tick
        out.status = msg.status
        data = encode_state(out) if self.signer is None else self.signer.encode(out)
        self._last = (key, data)
        if self.drop_fraction > 0.0 and msg.tick > 0 and self._drop_rng.random() < self.drop_fraction:
            self.dropped += 1
            return None
        self.forwarded += 1
        self.forwarded_initial += msg.tick == 0
        return data

    def diagnostic_values(self, now_ns):
        """(values, stale): the figures for /diagnostics, and whether the true state is missing or older than 1 s."""
        values = {'forwarded (total)': self.forwarded, 'forwarded initial states (tick 0)': self.forwarded_initial,
                  'dropped on purpose (drop_fraction)': self.dropped,
                  'refused inputs: non_finite': self.refused_inputs,
                  'refused inputs: malformed': self.malformed_inputs}
        if self.received_ns is None:
            values['age of newest true state (s)'] = 'never'
            return values, 'no true state received yet'
        age = (now_ns - self.received_ns) * 1e-9
        values['age of newest true state (s)'] = age
        return values, None if age < 1.0 else 'true state stale'
