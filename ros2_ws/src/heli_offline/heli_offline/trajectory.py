"""A closed-loop run as arrays, the one form that metrics, figures and comparisons read. No ROS import.

The offline simulation, the ROS harness and a rosbag all produce a `Trajectory`; `metrics.py` and
`plots.py` only ever see this, which is how the three paths give the same figures.
"""

from dataclasses import dataclass, field

import numpy as np


@dataclass
class Trajectory:
    t: np.ndarray            # (N,) s, control tick times
    eta: np.ndarray          # (N, 3) rad, true attitude at t
    eta_dot: np.ndarray      # (N, 3) rad/s, true rates at t
    eta_r: np.ndarray        # (N, 3) rad, reference at t
    delta: np.ndarray        # (N, 3) servo units, command computed at t (held until the next tick)
    eta_measured: np.ndarray = None      # (N, 3) rad, what the controller saw
    eta_dot_measured: np.ndarray = None  # (N, 3) rad/s
    divergence_time: float = None        # s, first time the state left its limits, or None
    meta: dict = field(default_factory=dict)

    @property
    def e1(self):
        return self.eta_r - self.eta

    def window(self, start=None, end=None):
        """The samples with start <= t <= end (either bound optional)."""
        mask = np.ones(self.t.shape, dtype=bool)
        if start is not None:
            mask &= self.t >= start
        if end is not None:
            mask &= self.t <= end

        def pick(a):
            return None if a is None else a[mask]
        return Trajectory(t=self.t[mask], eta=self.eta[mask], eta_dot=self.eta_dot[mask],
                          eta_r=self.eta_r[mask], delta=self.delta[mask],
                          eta_measured=pick(self.eta_measured), eta_dot_measured=pick(self.eta_dot_measured),
                          divergence_time=self.divergence_time, meta=dict(self.meta))

    def save_npz(self, path):
        arrays = {k: getattr(self, k) for k in ('t', 'eta', 'eta_dot', 'eta_r', 'delta',
                                                'eta_measured', 'eta_dot_measured') if getattr(self, k) is not None}
        np.savez_compressed(path, divergence_time=np.nan if self.divergence_time is None else self.divergence_time,
                            **arrays)

    @classmethod
    def load_npz(cls, path):
        with np.load(path) as data:
            div = float(data['divergence_time'])
            return cls(t=data['t'], eta=data['eta'], eta_dot=data['eta_dot'], eta_r=data['eta_r'],
                       delta=data['delta'],
                       eta_measured=data['eta_measured'] if 'eta_measured' in data else None,
                       eta_dot_measured=data['eta_dot_measured'] if 'eta_dot_measured' in data else None,
                       divergence_time=None if np.isnan(div) else div)
