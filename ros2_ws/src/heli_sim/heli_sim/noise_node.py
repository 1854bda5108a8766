"""sensor_noise: turns the plant's true state into the measured state (docs/model.md, "Sensor noise").

Adds zero-mean white Gaussian noise to eta and eta_dot, independent per channel, seeded, and keeps the
stamp and tick of the true state. The noise level is given as an SNR against the reference's RMS per
channel, or as explicit standard deviations. One draw of 6 numbers per new tick, in the order of
heli_sim.noise.SensorNoise: a retransmitted tick gets the same measurement again, not a new draw, which
keeps lockstep runs identical to the offline simulation.
"""

import sys

import numpy as np
from rclpy.node import Node

from heli_control.reference import reference_from_parameters
from heli_msgs.msg import AttitudeState
from heli_runtime.diagnostics import OK, WARN, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.param_schema import declared_defaults
from heli_runtime.params import NodeParameters, declared
from heli_runtime.timeutil import NodeClock
from heli_runtime.topics import MEASURED_STATE, TRUE_STATE, stream_qos
from heli_runtime.wire import StateSample, decode_state, encode_state, reader

from heli_sim.noise import noise_from_parameters

PARAMETERS = declared('heli_sim', 'sensor_noise')   # config/parameters/sensor_noise.yaml


def default_signal_rms():
    """RMS of angle and rate of reference_generator's default reference (the paper's sine), by the rule the
    scenario files use (the reference's own `rms`)."""
    rms_eta, rms_rate = reference_from_parameters(declared_defaults('heli_control', 'reference_generator')).rms()
    return rms_eta.tolist(), rms_rate.tolist()


class SensorNoiseNode(Node):
    def __init__(self, **kwargs):
        super().__init__('sensor_noise', **kwargs)
        self.params = NodeParameters(self, PARAMETERS)
        p = self.params.values()
        rms_eta, rms_rate = default_signal_rms()
        if len(p['signal_rms_eta']) == 3:
            rms_eta = p['signal_rms_eta']
        if len(p['signal_rms_eta_dot']) == 3:
            rms_rate = p['signal_rms_eta_dot']
        self.noise = noise_from_parameters(p['noise_mode'], p['seed'], p['snr_db'], (rms_eta, rms_rate),
                                           p['sigma_eta'], p['sigma_eta_dot'])
        self.drop_fraction = p['drop_fraction']
        self._drop_rng = np.random.default_rng(p['drop_seed'])
        self._last = None            # (tick, stamp, measured message) of the newest tick
        self.forwarded = 0
        self.forwarded_initial = 0   # of them, the plant's held initial state (tick 0), never dropped
        self.dropped = 0
        self.refused_inputs = 0      # non-finite true states
        self.malformed_inputs = 0    # samples that are not an AttitudeState
        self._warnings = ThrottledWarnings(self.get_logger())
        self.received_ns = None
        # Event-driven: a cycle (one measurement) taking longer than the true state's period is a
        # deadline miss; that period is the plant's state rate.
        self.monitor = CycleMonitor(p['expected_rate'])
        self._node_clock = NodeClock(self)
        # The true state is taken serialized and the measurement published serialized (heli_runtime.wire:
        # a fraction of the cost of rclpy's message objects). One measurement sample, refilled for every
        # new tick (the noise is added straight into its arrays); its bytes are also what a retransmitted
        # tick is answered with.
        self._out = StateSample()
        self._out.eta, self._out.eta_dot = np.zeros(3), np.zeros(3)
        publish_qos, subscribe_qos = stream_qos(p['stream_reliability'])
        self.pub = self.create_publisher(AttitudeState, MEASURED_STATE, publish_qos)
        self.on_true_state_data = reader(decode_state, self._on_true_state, self._refuse_malformed)
        self.create_subscription(AttitudeState, TRUE_STATE, self.on_true_state_data, subscribe_qos, raw=True)
        # Stamped with the node's clock: this node has no timing mode of its own (it forwards whatever
        # the plant publishes), so under the lockstep stack's `peer_clock: stamps` that is system time.
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics)
        self.get_logger().info(f"noise {p['noise_mode']}: {self.noise.describe()}")

    def _refuse_malformed(self, reason):
        self.malformed_inputs += 1
        self._warnings.warn('malformed', f'dropped a true state that is not a message of its type: {reason} '
                            f'({self.malformed_inputs} so far)')

    def _on_true_state(self, msg):
        stamp = msg.header.stamp
        key = (msg.tick, stamp.sec, stamp.nanosec)
        if self._last is not None and self._last[0] == key:
            # A retransmitted tick (lockstep): the same measurement again, no new draw. A measurement
            # dropped on purpose goes out now, as a lost DDS sample would on retransmission.
            self.pub.publish(self._last[1])
            return
        started = self.monitor.begin()
        out = self._out
        if not self.noise.measure_into(msg.eta, msg.eta_dot, out.eta, out.eta_dot):
            self.refused_inputs += 1   # never forwarded: a measurement is made of a real state
            self._warnings.warn('non_finite', f'dropped a non-finite true state ({self.refused_inputs} so far)')
            return
        self.received_ns = self._node_clock.now_ns()
        out.header = msg.header
        out.tick = msg.tick
        out.status = msg.status
        data = encode_state(out)
        self._last = (key, data)
        # The plant's held initial state (tick 0: lockstep's first tick, realtime's states before the start
        # gate opens) is never dropped: the loss models the flight's link, and a realtime plant's gate
        # waits for a run of prompt answers, which a 30 % loss would hold shut for seconds.
        if self.drop_fraction > 0.0 and msg.tick > 0 and self._drop_rng.random() < self.drop_fraction:
            self.dropped += 1
        else:
            self.forwarded += 1
            self.forwarded_initial += msg.tick == 0
            self.pub.publish(data)
        self.monitor.end(started)

    def _diagnostics(self, elapsed):
        values = self.monitor.report(elapsed)
        values['forwarded (total)'] = self.forwarded
        values['forwarded initial states (tick 0)'] = self.forwarded_initial
        values['dropped on purpose (drop_fraction)'] = self.dropped
        values['refused inputs: non_finite'] = self.refused_inputs
        values['refused inputs: malformed'] = self.malformed_inputs
        if self.received_ns is None:
            values['age of newest true state (s)'] = 'never'
            return WARN, 'no true state received yet', values
        age = (self.get_clock().now().nanoseconds - self.received_ns) * 1e-9
        values['age of newest true state (s)'] = age
        return (OK, 'forwarding', values) if age < 1.0 else (WARN, 'true state stale', values)


def main(args=None):
    return run_node(SensorNoiseNode, 'sensor_noise', args)


if __name__ == '__main__':
    sys.exit(main())
