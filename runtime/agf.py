"""Adaptive gait frequency, Ding et al. 2022, eq. (15):

    dK/dt = C_k (1 - K) + C_pdd |pdd_c|^2 - C_kG |k_G|^2,   rate_min <= dK/dt <= rate_max,
    k_min <= K <= k_max.

K scales the step frequency (a step lasts stance_duration / K) and the LMPC's Ts (Ts / K): it
returns to 1, rises when the CoM accelerates hard (a push), falls with large centroidal angular
momentum k_G (fast limbs).
"""

from __future__ import annotations

import numpy as np

from stepmpc.config.gait import AdaptiveFrequency


class AdaptiveGaitFrequency:
    def __init__(self, cfg: AdaptiveFrequency):
        self.cfg = cfg
        self.k = 1.0

    def update(self, dt: float, com_acceleration: np.ndarray, angular_momentum: np.ndarray) -> float:
        """Advance K by dt (s) given the CoM acceleration (m/s^2) and the centroidal angular
        momentum (N m s), both world frame; returns K."""
        c = self.cfg
        # |a|^2 as np.dot takes it (the same BLAS dot), through the arrays' own method: cheaper per tick.
        acc, momentum = np.asarray(com_acceleration, float), np.asarray(angular_momentum, float)
        rate = c.c_k * (1.0 - self.k) + c.c_acc * float(acc.dot(acc)) - c.c_momentum * float(momentum.dot(momentum))
        rate = min(max(rate, c.rate_min), c.rate_max)
        self.k = min(max(self.k + rate * dt, c.k_min), c.k_max)
        return self.k
