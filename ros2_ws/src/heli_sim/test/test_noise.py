"""Sensor noise (docs/model.md, "Sensor noise") and the disturbance torque f_d(t) of eq. (51)."""

import math
import subprocess
import sys

import numpy as np
import pytest

from heli_control.reference import DEG, SineReference

from heli_sim.disturbance import Disturbance
from heli_sim.noise import BLOCK, SensorNoise, sigma_from_snr

# ----- noise -----

def test_sigma_from_snr():
    rms = np.array([1.0, 2.0, 0.5])
    np.testing.assert_allclose(sigma_from_snr(rms, 50.0), rms * 10 ** -2.5, rtol=1e-15)
    np.testing.assert_allclose(sigma_from_snr(rms, 20.0), rms * 0.1, rtol=1e-15)
    np.testing.assert_allclose(sigma_from_snr(rms, 0.0), rms, rtol=0)
    noise = SensorNoise.from_snr(50.0, rms, 0.1 * rms)
    np.testing.assert_allclose(noise.sigma, np.concatenate([rms, 0.1 * rms]) * 10 ** -2.5, rtol=1e-15)


def test_paper_sine_sigmas():
    rms_eta, rms_rate = SineReference().rms()
    noise = SensorNoise.from_snr(50.0, rms_eta, rms_rate)
    sigma_deg = noise.sigma / DEG
    assert np.all(np.abs(sigma_deg[:3] - [0.022, 0.033, 0.044]) <= 1e-3)
    # Exactly: A_i / sqrt(2) * 10^-2.5 on angles, 0.1 A_i / sqrt(2) * 10^-2.5 on rates.
    amp = np.array([10.0, 15.0, 20.0])
    np.testing.assert_allclose(sigma_deg[:3], amp / math.sqrt(2) * 10 ** -2.5, rtol=1e-12)
    np.testing.assert_allclose(sigma_deg[3:], 0.1 * amp / math.sqrt(2) * 10 ** -2.5, rtol=1e-12)


def test_sample_statistics():
    sigma_eta = np.array([0.01, 0.02, 0.03])
    sigma_rate = np.array([0.5, 1.0, 2.0])
    noise = SensorNoise(sigma_eta, sigma_rate, seed=42)
    samples = np.array([noise.sample() for _ in range(100_000)])
    sigma = np.concatenate([sigma_eta, sigma_rate])
    std = samples.std(axis=0)
    assert np.all(np.abs(std / sigma - 1.0) <= 0.05), std / sigma
    # Mean within 5 standard errors of zero.
    assert np.all(np.abs(samples.mean(axis=0)) <= 5 * sigma / math.sqrt(len(samples)))
    # Independent channels.
    corr = np.corrcoef(samples.T)
    assert np.max(np.abs(corr - np.eye(6))) < 0.02


def test_draw_order_is_angles_then_rates():
    # The contract shared with the ROS noise node: one standard normal vector of 6 per measurement.
    sigma = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    noise = SensorNoise(sigma[:3], sigma[3:], seed=9)
    rng = np.random.default_rng(9)
    for _ in range(5):
        np.testing.assert_array_equal(noise.sample(), rng.standard_normal(6) * sigma)


def test_apply_adds_the_sample():
    a = SensorNoise((0.1, 0.2, 0.3), (0.4, 0.5, 0.6), seed=3)
    b = SensorNoise((0.1, 0.2, 0.3), (0.4, 0.5, 0.6), seed=3)
    eta = np.array([1.0, 2.0, 3.0])
    eta_dot = np.array([-1.0, 0.0, 1.0])
    for _ in range(3):
        m_eta, m_rate = a.apply(eta, eta_dot)
        n = b.sample()
        np.testing.assert_array_equal(m_eta, eta + n[:3])
        np.testing.assert_array_equal(m_rate, eta_dot + n[3:])


def test_block_draws_are_the_stream_of_one_draw_per_sample():
    """`sample` takes its rows from blocks; across block ends, and mixed with `sample_many` and `reset`,
    the values are those of one generator call of 6 per measurement."""
    sigma = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    noise = SensorNoise(sigma[:3], sigma[3:], seed=21)
    rng = np.random.default_rng(21)
    kept = []
    for k in range(3 * BLOCK + 5):
        row = noise.sample()
        assert row.shape == (6,) and not row.flags.writeable
        assert np.array_equal(row, rng.standard_normal(6) * sigma), k
        kept.append((row, row.copy()))
    for n in (7, 0, BLOCK, 2 * BLOCK + 3):
        want = np.array([rng.standard_normal(6) * sigma for _ in range(n)]).reshape(n, 6)
        assert np.array_equal(noise.sample_many(n), want), n
        assert np.array_equal(noise.sample(), rng.standard_normal(6) * sigma)
    assert all(np.array_equal(row, copy) for row, copy in kept)   # rows handed out keep their values
    noise.reset()
    assert np.array_equal(noise.sample(), np.random.default_rng(21).standard_normal(6) * sigma)


def test_measure_into_writes_apply_and_draws_only_for_a_finite_state():
    a = SensorNoise((0.1, 0.2, 0.3), (0.4, 0.5, 0.6), seed=3)
    b = SensorNoise((0.1, 0.2, 0.3), (0.4, 0.5, 0.6), seed=3)
    out_eta, out_rate = np.zeros(3), np.zeros(3)
    want_eta = None
    for k in range(5):
        eta, eta_dot = np.array([1.0, 2.0, 3.0]) * k, np.array([-1.0, 0.0, 1.0])
        if k == 2:
            eta[1] = math.nan
            assert not a.measure_into(eta, eta_dot, out_eta, out_rate)
            assert np.array_equal(out_eta, want_eta)     # left as it was
            continue
        want_eta, want_rate = b.apply(eta, eta_dot)
        assert a.measure_into(eta, eta_dot, out_eta, out_rate)
        assert np.array_equal(out_eta, want_eta) and np.array_equal(out_rate, want_rate), k
    eta_dot = np.array([0.0, math.inf, 0.0])
    assert not a.measure_into(np.zeros(3), eta_dot, out_eta, out_rate)


def test_same_seed_same_sequence_and_reset():
    a = SensorNoise((1, 1, 1), (1, 1, 1), seed=5)
    b = SensorNoise((1, 1, 1), (1, 1, 1), seed=5)
    first = np.array([a.sample() for _ in range(100)])
    np.testing.assert_array_equal(first, np.array([b.sample() for _ in range(100)]))
    a.reset()
    np.testing.assert_array_equal(first, np.array([a.sample() for _ in range(100)]))
    # Not a constant: consecutive samples differ.
    assert not np.array_equal(first[0], first[1])


def test_different_seeds_differ():
    a = SensorNoise((1, 1, 1), (1, 1, 1), seed=1)
    b = SensorNoise((1, 1, 1), (1, 1, 1), seed=2)
    sa = np.array([a.sample() for _ in range(10)])
    sb = np.array([b.sample() for _ in range(10)])
    assert np.all(sa != sb)


def test_off_and_describe():
    noise = SensorNoise.off()
    for _ in range(3):
        assert noise.sample().tolist() == [0.0] * 6
    d = SensorNoise((0.1, 0.2, 0.3), (0.4, 0.5, 0.6), seed=8).describe()
    assert d == {'seed': 8, 'sigma_eta': [0.1, 0.2, 0.3], 'sigma_eta_dot': [0.4, 0.5, 0.6]}


@pytest.mark.parametrize('sigma_eta, sigma_rate', [
    ((0.1, 0.2), (0.1, 0.2, 0.3)),
    ((0.1, -0.2, 0.3), (0.1, 0.2, 0.3)),
    ((0.1, 0.2, 0.3), (0.1, math.nan, 0.3)),
    ((0.1, 0.2, 0.3), (0.1, math.inf, 0.3)),
])
def test_bad_sigma(sigma_eta, sigma_rate):
    with pytest.raises(ValueError, match='noise sigma'):
        SensorNoise(sigma_eta, sigma_rate)


def test_bad_snr_or_rms():
    with pytest.raises(ValueError, match='snr_db'):
        sigma_from_snr([1.0, 1.0, 1.0], math.nan)
    with pytest.raises(ValueError, match='rms'):
        sigma_from_snr([1.0, -1.0, 1.0], 50.0)
    with pytest.raises(ValueError, match='rms'):
        sigma_from_snr([1.0, math.inf, 1.0], 50.0)


# ----- disturbance -----

def test_from_seed_coefficients_in_half_open_unit_interval():
    values = np.array([Disturbance.from_seed(seed).coefficients for seed in range(300)])
    assert values.shape == (300, 3, 2)
    assert np.all(values > 0.0) and np.all(values <= 1.0)
    # Uniform over the interval: both ends are reached.
    assert values.min() < 0.01 and values.max() > 0.99
    assert abs(values.mean() - 0.5) < 0.02


def test_from_seed_is_reproducible():
    a = Disturbance.from_seed(7)
    b = Disturbance.from_seed(7)
    np.testing.assert_array_equal(a.coefficients, b.coefficients)
    assert a.seed == 7
    assert not np.array_equal(a.coefficients, Disturbance.from_seed(8).coefficients)
    assert a.describe() == {'seed': 7, 'frequency': 10.0, 'coefficients': a.coefficients.tolist()}


def test_value_matches_formula():
    c = np.array([[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]])
    dist = Disturbance(c)
    for t in (0.0, 0.1, 0.157, 1.0, 33.3):
        s = math.sin(10.0 * t)
        assert dist(t) == pytest.approx((0.1 + 0.2 * s, 0.3 + 0.4 * s, 0.5 + 0.6 * s), rel=1e-15, abs=1e-16)
    seeded = Disturbance.from_seed(3)
    k = seeded.coefficients
    t = 2.5
    expected = k[:, 0] + k[:, 1] * math.sin(10.0 * t)
    assert seeded(t) == pytest.approx(tuple(expected), rel=1e-15)
    other = Disturbance(c, frequency=2.0)
    assert other(0.25)[0] == pytest.approx(0.1 + 0.2 * math.sin(0.5), rel=1e-15)


def test_none_is_zero():
    dist = Disturbance.none()
    assert dist(1.234) == (0.0, 0.0, 0.0)


@pytest.mark.parametrize('coefficients, word', [
    (np.zeros((2, 2)), 'shape'), (np.zeros(6), 'shape'), ([[0, 0], [0, math.nan], [0, 0]], 'non-finite')])
def test_bad_coefficients(coefficients, word):
    with pytest.raises(ValueError, match=word):
        Disturbance(coefficients)


def test_the_measurement_is_compiled_when_the_noise_is_made():
    """A realtime noise node must not stop at its first measurement to compile: in a fresh process the
    compiled measurement exists right after construction, and a measurement into a message's arrays
    (float64, as rosidl gives them) adds no other compilation."""
    code = ('import numpy as np\n'
            'from heli_sim.noise import SensorNoise, _measure\n'
            'assert not _measure.signatures\n'
            'noise = SensorNoise([0.1] * 3, [0.2] * 3, seed=1)\n'
            'made = len(_measure.signatures)\n'
            'out = np.zeros(3), np.zeros(3)\n'
            'assert noise.measure_into(np.array([0.1, 0.2, 0.3]), np.zeros(3), *out)\n'
            'print(made, len(_measure.signatures))\n')
    done = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True, timeout=300)
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == '1 1'


def test_noise_from_parameters_in_each_mode():
    """The one builder of the noise, for the node and the scenario files: snr against the given signal RMS,
    explicit sigmas, or off; an unknown mode is refused by name."""
    from heli_sim.noise import noise_from_parameters, sigma_from_snr
    rms = ([0.1, 0.2, 0.3], [0.01, 0.02, 0.03])
    snr = noise_from_parameters('snr', 4, 50.0, rms)
    np.testing.assert_array_equal(snr.sigma, np.concatenate([sigma_from_snr(rms[0], 50.0),
                                                             sigma_from_snr(rms[1], 50.0)]))
    assert snr.seed == 4
    sigma = noise_from_parameters('sigma', 5, sigma_eta=[1e-4, 2e-4, 3e-4], sigma_eta_dot=[1e-3, 2e-3, 3e-3])
    assert sigma.sigma.tolist() == [1e-4, 2e-4, 3e-4, 1e-3, 2e-3, 3e-3]
    assert noise_from_parameters('off', 6).sigma.tolist() == [0.0] * 6
    with pytest.raises(ValueError, match="parameter noise_mode: expected one of snr, sigma, off, got 'loud'"):
        noise_from_parameters('loud', 0)


def test_disturbance_from_parameters_in_each_form():
    """Six coefficients rule (the seed kept only when they are its draw); [0.0] with a seed is its draw,
    without one no disturbance; any other length is refused naming the parameter."""
    from heli_sim.disturbance import Disturbance, disturbance_from_parameters
    drawn = Disturbance.from_seed(3, 7.0)
    given = disturbance_from_parameters(drawn.coefficients.reshape(-1).tolist(), 3, 7.0)
    assert given.seed == 3 and given.frequency == 7.0
    np.testing.assert_array_equal(given.coefficients, drawn.coefficients)
    other = disturbance_from_parameters([0.1, 0.2, 0.3, 0.4, 0.5, 0.6], 3, 10.0)
    assert other.seed is None and other.coefficients.tolist() == [[0.1, 0.2], [0.3, 0.4], [0.5, 0.6]]
    seeded = disturbance_from_parameters([0.0], 3, 7.0)
    np.testing.assert_array_equal(seeded.coefficients, drawn.coefficients)
    assert seeded.seed == 3
    assert disturbance_from_parameters([0.0], -1, 10.0).coefficients.tolist() == [[0.0, 0.0]] * 3
    with pytest.raises(ValueError, match=r'parameter disturbance_coefficients: expected 6 values \(or \[0.0\]\), '
                                         r'got \[0.1, 0.2\]'):
        disturbance_from_parameters([0.1, 0.2], -1, 10.0)
