"""Additive sensor noise on the measured attitude and rates (docs/model.md, "Sensor noise"). No ROS import.

Zero-mean white Gaussian, independent per channel, seeded. With a signal-to-noise ratio SNR (dB) the
standard deviation of each channel is `sigma_i = rms_i * 10^(-SNR/20)`, `rms_i` the RMS of the reference
on that channel (for the paper's sine, A_i/sqrt(2) on angles and 0.1 A_i/sqrt(2) on rates).
"""

import math

import numpy as np

from heli_runtime.jit import numba_for

njit = numba_for(__file__).njit

# Rows drawn at once for `sample`: one generator call per BLOCK measurements instead of one per measurement.
BLOCK = 256


def sigma_from_snr(rms, snr_db):
    """Noise standard deviation giving `snr_db` against a signal of RMS `rms` (array-like)."""
    rms = np.asarray(rms, dtype=float)
    if not np.isfinite(snr_db):
        raise ValueError(f'snr_db: expected a finite number, got {snr_db!r}')
    if np.any(rms < 0) or not np.all(np.isfinite(rms)):
        raise ValueError(f'rms: expected finite non-negative values, got {rms.tolist()}')
    return rms * 10.0 ** (-snr_db / 20.0)


@njit(cache=True, nogil=True)
def _measure(eta, eta_dot, block, row, out_eta, out_eta_dot):
    """`apply` with noise row `row` of `block`, into the out arrays; False (nothing written) for a state
    with a non-finite value."""
    for i in range(3):
        if not (math.isfinite(eta[i]) and math.isfinite(eta_dot[i])):
            return False
    for i in range(3):
        out_eta[i] = eta[i] + block[row, i]
        out_eta_dot[i] = eta_dot[i] + block[row, 3 + i]
    return True


class SensorNoise:
    """Draws one noise sample per measurement: 3 angle channels then 3 rate channels, in that order.

    The draw order is part of the contract: the offline simulation and the ROS noise node use the same
    seed and order, so that a lockstep run reproduces an offline run exactly. The generator fills an
    array in that same order, so `sample` takes its rows from blocks of BLOCK draws (the same stream, at a
    fraction of the cost of one generator call per row), and `sample_many` continues the same stream.
    """

    def __init__(self, sigma_eta, sigma_eta_dot, seed=0):
        self.sigma = np.concatenate([np.asarray(sigma_eta, float), np.asarray(sigma_eta_dot, float)])
        if self.sigma.shape != (6,):
            raise ValueError(f'noise sigma: expected 3 angle and 3 rate values, got {self.sigma.tolist()}')
        if not np.all(np.isfinite(self.sigma)) or np.any(self.sigma < 0):
            raise ValueError(f'noise sigma: expected finite non-negative values, got {self.sigma.tolist()}')
        self.seed = seed
        self.reset()
        # `measure_into` compiled (or loaded from numba's cache) now, for the float64 arrays of a message and
        # the read-only block: a node's first measurement must not stop the loop to compile (0.2 s and
        # more here, numba's lazy imports included).
        scratch = np.zeros(3)
        _measure(scratch, scratch, self._readonly(np.zeros((1, 6))), 0, np.zeros(3), np.zeros(3))

    @classmethod
    def from_snr(cls, snr_db, rms_eta, rms_eta_dot, seed=0):
        return cls(sigma_from_snr(rms_eta, snr_db), sigma_from_snr(rms_eta_dot, snr_db), seed)

    @classmethod
    def off(cls):
        return cls(np.zeros(3), np.zeros(3))

    def reset(self):
        self._rng = np.random.default_rng(self.seed)
        self._block = np.zeros((0, 6))      # drawn rows, scaled; those from _next on not handed out yet
        self._next = 0

    def sample(self):
        """One noise vector (6,): [eta noise (rad), eta_dot noise (rad/s)]. A read-only view of a row of the
        current block (blocks are never refilled in place, so a kept row keeps its values)."""
        if self._next == len(self._block):
            self._refill()
        self._next += 1
        return self._block[self._next - 1]

    def _refill(self):
        self._block = self._readonly(self._rng.standard_normal((BLOCK, 6)) * self.sigma)
        self._next = 0

    @staticmethod
    def _readonly(block):
        block.setflags(write=False)
        return block

    def sample_many(self, n):
        """The next n noise vectors at once, (n, 6): row j equals what the j-th of n successive `sample()`
        calls returns (the generator fills the array in the same order), so a simulation may draw a
        whole batch of ticks in one call and stay on the same stream."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 0:
            raise ValueError(f'noise sample count: expected an integer >= 0, got {n!r}')
        n = int(n)
        held = self._block[self._next:self._next + n]
        self._next += len(held)
        if len(held) == n:
            return held.copy()
        return np.concatenate([held, self._rng.standard_normal((n - len(held), 6)) * self.sigma])

    def apply(self, eta, eta_dot):
        n = self.sample()
        return np.asarray(eta, float) + n[:3], np.asarray(eta_dot, float) + n[3:]

    def measure_into(self, eta, eta_dot, out_eta, out_eta_dot):
        """`apply` for float64 arrays of 3, written into `out_eta` and `out_eta_dot`, and only for a finite
        state: True if it was measured (one sample drawn), False for a non-finite value (no draw). One
        compiled call (the same sums as `apply`)."""
        if self._next == len(self._block):
            self._refill()
        if not _measure(eta, eta_dot, self._block, self._next, out_eta, out_eta_dot):
            return False
        self._next += 1
        return True

    def describe(self):
        return {'seed': self.seed, 'sigma_eta': self.sigma[:3].tolist(), 'sigma_eta_dot': self.sigma[3:].tolist()}


NOISE_MODES = ('snr', 'sigma', 'off')


def noise_from_parameters(mode, seed, snr_db=None, signal_rms=None, sigma_eta=None, sigma_eta_dot=None):
    """The sensor noise of sensor_noise's parameters: `snr` against `signal_rms` ((rms of the angles, rms of
    the rates), 3 values each), `sigma` with explicit standard deviations, or `off`. The one builder of the
    noise, for the node and for a scenario file."""
    if mode == 'snr':
        return SensorNoise.from_snr(snr_db, signal_rms[0], signal_rms[1], seed)
    if mode == 'sigma':
        return SensorNoise(sigma_eta, sigma_eta_dot, seed)
    if mode == 'off':
        return SensorNoise(np.zeros(3), np.zeros(3), seed)
    raise ValueError(f"parameter noise_mode: expected one of {', '.join(NOISE_MODES)}, got {mode!r}")
