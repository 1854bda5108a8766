"""sensor_noise: turns the plant's true state into the measured state (docs/model.md, "Sensor noise").

Adds zero-mean white Gaussian noise to eta and eta_dot, independent per channel, seeded, and keeps the
stamp and tick of the true state. The noise level is given as an SNR against the reference's RMS per
channel, or as explicit standard deviations. One draw of 6 numbers per new tick, in the order of
heli_sim.noise.SensorNoise: a retransmitted tick gets the same measurement again, not a new draw, which
keeps lockstep runs identical to the offline simulation.

With `command_auth` on (the default) only true states signed with the key of `command_key_file` are used
(heli_runtime.stream_auth.StreamGuard: unsigned, forged, replayed samples are refused and counted, a second
writer or link on true_state is an ERROR on /diagnostics), and every measurement is signed with it as link
`link_id`; without a key the node refuses to start unless `command_auth` is off.
"""

import sys

from rclpy.node import Node

from heli_control.reference import reference_from_parameters
from heli_msgs.msg import AttitudeState
from heli_runtime.diagnostics import ERROR, OK, WARN, CycleMonitor, DiagnosticsPublisher, ThrottledWarnings
from heli_runtime.node_main import run_node
from heli_runtime.param_schema import declared_defaults
from heli_runtime.params import NodeParameters, declared
from heli_runtime.signing import STATE_TYPE
from heli_runtime.stream_auth import StreamGuard, describe_signer, reader_key, verified_reader, writer_signer
from heli_runtime.timeutil import NodeClock
from heli_runtime.topics import MEASURED_STATE, TRUE_STATE, stream_qos
from heli_runtime.topics import STREAM_QOS_OVERRIDES as QOS_OVERRIDES
from heli_runtime.wire import decode_state

from heli_sim.noise import noise_from_parameters
from heli_sim.noise_loop import NoiseLoop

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
        noise = noise_from_parameters(p['noise_mode'], p['seed'], p['snr_db'], (rms_eta, rms_rate),
                                      p['sigma_eta'], p['sigma_eta_dot'])
        self._warnings = ThrottledWarnings(self.get_logger())
        self.loop = NoiseLoop(noise, p['drop_fraction'], p['drop_seed'], self._warnings.warn,
                              writer_signer(p, STATE_TYPE))
        self.guard = StreamGuard(TRUE_STATE, STATE_TYPE, reader_key(p, 'true states', 'the plant signs'),
                                 self._warnings.warn, 'true_state sample', 'true state', 'true states', 'plant',
                                 p['command_max_skew'])
        if self.guard.verifier is None:
            self.get_logger().warn('command_auth off: true states are not authenticated, any writer on true_state '
                                   'is used')
        # Event-driven: a cycle (one measurement) taking longer than the true state's period is a
        # deadline miss; that period is the plant's state rate.
        self.monitor = CycleMonitor(p['expected_rate'])
        self._node_clock = NodeClock(self)
        publish_qos, subscribe_qos = stream_qos(p['stream_reliability'])
        self.pub = self.create_publisher(AttitudeState, MEASURED_STATE, publish_qos,
                                         qos_overriding_options=QOS_OVERRIDES)
        self.on_true_state_data = verified_reader(decode_state, self.guard.admit, self._on_true_state,
                                                  self.loop.malformed)
        self.create_subscription(AttitudeState, TRUE_STATE, self.on_true_state_data, subscribe_qos, raw=True,
                                 qos_overriding_options=QOS_OVERRIDES)
        # Stamped with the node's clock: this node has no timing mode of its own (it forwards whatever
        # the plant publishes), so under the lockstep stack's `peer_clock: stamps` that is system time.
        self.diagnostics = DiagnosticsPublisher(self, self._diagnostics)
        self.get_logger().info(f"noise {p['noise_mode']}: {noise.describe()}")

    def _on_true_state(self, msg):
        loop = self.loop
        started = self.monitor.begin()
        made = loop.forwarded + loop.dropped
        data = loop.on_true_state(msg, self._node_clock.now_ns())
        if data is not None:
            self.pub.publish(data)
        if loop.forwarded + loop.dropped != made:     # a new measurement: one cycle (a retransmit is none)
            self.monitor.end(started)

    def _diagnostics(self, elapsed):
        values = self.monitor.report(elapsed)
        loop_values, problem = self.loop.diagnostic_values(self.get_clock().now().nanoseconds)
        values.update(loop_values)
        security = self.guard.report(values, self.count_publishers(TRUE_STATE))
        describe_signer(self.loop.signer, values, 'measurement')
        if security:
            return ERROR, f'{problem}; {security}' if problem else security, values
        if problem:
            return WARN, problem, values
        if self.guard.verifier is None:
            return WARN, 'forwarding; true-state authentication off (command_auth off)', values
        return OK, 'forwarding', values


def main(args=None):
    return run_node(SensorNoiseNode, 'sensor_noise', args)


if __name__ == '__main__':
    sys.exit(main())
