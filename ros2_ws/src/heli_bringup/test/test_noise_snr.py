"""The sensor noise measured, not restated: the SNR of a run is 50 dB per channel, offline (the scenario's
noise) and from the noise node in its default mode (`noise_mode: snr`, every parameter at its default).

Measured SNR of a channel: 20 log10(signal RMS / RMS of (measured - true)), the signal RMS being the one
the noise is defined against (docs/model.md, "Sensor noise": the paper's sine, A/sqrt(2) on angles, 0.1 A/sqrt(2) on
rates). The estimate's spread: the RMS of n Gaussian samples has a relative standard deviation of
1/sqrt(2 n), i.e. 8.686/sqrt(2 n) dB: 0.061 dB for the 10 000 ticks of a 20 s offline run, 0.087 dB for
the node's 5 000 measurements. Tolerances: 4 times that.
"""

import math
import time

import numpy as np
import rclpy
from rclpy.context import Context
from rclpy.executors import SingleThreadedExecutor
from rclpy.node import Node
from rclpy.parameter import Parameter

from heli_msgs.msg import AttitudeState
from heli_offline.scenario import load_scenario
from heli_offline.simulation import run_offline
from heli_runtime.topics import MEASURED_STATE, STREAM_QOS, TRUE_STATE
from heli_sim.noise_node import SensorNoiseNode

SNR_DB = 50.0
AMPLITUDE = np.radians([10.0, 15.0, 20.0])     # the paper's sine
SIGNAL_RMS = np.concatenate([AMPLITUDE / math.sqrt(2), 0.1 * AMPLITUDE / math.sqrt(2)])


def _tolerance_db(n):
    return 4 * 20 * math.log10(math.e) / math.sqrt(2 * n)


def measured_snr_db(noise):
    """Per channel, from an (n, 6) array of noise samples (angles then rates)."""
    return 20 * np.log10(SIGNAL_RMS / np.sqrt(np.mean(np.asarray(noise) ** 2, axis=0)))


def test_offline_run_has_50_db_of_noise():
    scenario = load_scenario('paper', {'duration': 20.0})
    assert scenario.noise_config['mode'] == 'snr' and scenario.noise_config['snr_db'] == SNR_DB
    traj = run_offline(scenario)
    noise = np.hstack([traj.eta_measured - traj.eta, traj.eta_dot_measured - traj.eta_dot])
    snr = measured_snr_db(noise)
    tol = _tolerance_db(len(noise))
    print(f'offline run, {len(noise)} ticks: SNR per channel {np.round(snr, 3).tolist()} dB (tolerance {tol:.2f})')
    np.testing.assert_allclose(snr, SNR_DB, rtol=0, atol=tol)
    assert np.all(np.abs(np.mean(noise, axis=0)) < 4 * np.std(noise, axis=0) / math.sqrt(len(noise))), 'not zero-mean'


def test_noise_node_in_its_default_snr_mode_measures_50_db(ros_domain_id):
    n = 5000
    ctx = Context()
    rclpy.init(context=ctx, domain_id=ros_domain_id)
    # every parameter at its default (snr mode, 50 dB) but the authentication of the driver's true states
    node = SensorNoiseNode(context=ctx, parameter_overrides=[Parameter('command_auth', value='off')])
    driver = Node('snr_driver', context=ctx)
    pub = driver.create_publisher(AttitudeState, TRUE_STATE, STREAM_QOS)
    out = []
    driver.create_subscription(AttitudeState, MEASURED_STATE, out.append, 100)
    executor = SingleThreadedExecutor(context=ctx)
    executor.add_node(node)
    executor.add_node(driver)
    try:
        assert node.get_parameter('noise_mode').value == 'snr' and node.get_parameter('snr_db').value == SNR_DB
        deadline = time.monotonic() + 10.0
        while not (pub.get_subscription_count() and node.pub.get_subscription_count()):
            assert time.monotonic() < deadline, 'no discovery'
            executor.spin_once(timeout_sec=0.01)
        eta, eta_dot = (0.1, -0.2, 0.3), (0.01, 0.02, -0.03)
        batch = 40                            # within the subscriptions' queue depth (50)
        for first in range(0, n, batch):
            for k in range(first, first + batch):
                msg = AttitudeState(eta=list(eta), eta_dot=list(eta_dot), tick=k)
                msg.header.stamp.sec, msg.header.stamp.nanosec = divmod(k * 2_000_000, 1_000_000_000)
                pub.publish(msg)
            deadline = time.monotonic() + 10.0
            while len(out) < first + batch and time.monotonic() < deadline:
                executor.spin_once(timeout_sec=0.01)
        assert len(out) == n and [m.tick for m in out] == list(range(n))
    finally:
        executor.shutdown()
        node.destroy_node()
        driver.destroy_node()
        rclpy.try_shutdown(context=ctx)
    noise = np.array([[*(np.array(m.eta) - eta), *(np.array(m.eta_dot) - eta_dot)] for m in out])
    snr = measured_snr_db(noise)
    tol = _tolerance_db(n)
    print(f'noise node, default snr mode, {n} measurements: SNR per channel {np.round(snr, 3).tolist()} dB '
          f'(tolerance {tol:.2f})')
    np.testing.assert_allclose(snr, SNR_DB, rtol=0, atol=tol)
    # The same noise level as the scenario's (which the stack passes to the node as sigma).
    np.testing.assert_allclose(node.loop.noise.sigma, load_scenario('paper').noise.sigma, rtol=1e-12)
