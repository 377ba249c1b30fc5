"""Excitation trajectories: a finite Fourier series per joint (the usual form for identification
experiments), faded in from rest. Richness is the number of harmonics and the band they cover."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Fourier:
    """q_d(t) = start + s(t)·sum_k (a_jk sin(2π k f0 t) + b_jk cos(2π k f0 t) - b_jk),
    s(t) a smooth fade-in over `fade` [s]; f0 [Hz], a, b (n_joints, K) [rad]."""

    start: np.ndarray
    f0: float
    a: np.ndarray
    b: np.ndarray
    fade: float = 1.5

    @classmethod
    def draw(cls, rng: np.random.Generator, center, lower, upper, harmonics: int,
             band: float, amplitude: float) -> Fourier:
        """Random coefficients with `harmonics` terms up to `band` [Hz], each joint swinging
        about 2·`amplitude` [rad] peak to peak around `center`, kept 0.1 rad inside
        [lower, upper]."""
        center = np.asarray(center, float)
        n = len(center)
        f0 = band / harmonics
        k = np.arange(1, harmonics + 1)
        # falling with frequency so that accelerations stay in a drive's range
        weight = rng.uniform(0.3, 1.0, (n, harmonics)) / k ** 0.7
        phase = rng.uniform(0, 2 * np.pi, (n, harmonics))
        a, b = weight * np.cos(phase), weight * np.sin(phase)
        t = np.linspace(0, 1 / f0, 2000)
        arg = 2 * np.pi * f0 * np.outer(k, t)
        shape = a @ np.sin(arg) + b @ (np.cos(arg) - 1.0)   # (n, len(t))
        lo, hi = shape.min(axis=1), shape.max(axis=1)
        lower, upper = np.asarray(lower, float) + 0.1, np.asarray(upper, float) - 0.1
        room = np.maximum(np.minimum(upper - lower, 4.0), 0.1)
        scale = np.minimum(2 * amplitude * rng.uniform(0.6, 1.0, n), room) / np.maximum(hi - lo, 1e-9)
        # the swing is centred on `center` and then moved, if needed, to stay inside the limits
        start = center - scale * (hi + lo) / 2
        start = np.maximum(start, lower - scale * lo)
        start = np.minimum(start, upper - scale * hi)
        return cls(start, f0, a * scale[:, None], b * scale[:, None])

    def __call__(self, t: float):
        """(q_d, dq_d, ddq_d) at time t [s]."""
        k = np.arange(1, self.a.shape[1] + 1)
        w = 2 * np.pi * self.f0 * k
        s, c = np.sin(w * t), np.cos(w * t)
        x = self.a @ s + self.b @ (c - 1.0)
        dx = self.a @ (w * c) - self.b @ (w * s)
        ddx = -(self.a @ (w * w * s)) - self.b @ (w * w * c)
        if t < self.fade:
            u = t / self.fade
            e, de, dde = u ** 3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2 / self.fade, \
                60 * u * (1 - u) * (1 - 2 * u) / self.fade ** 2
        else:
            e, de, dde = 1.0, 0.0, 0.0
        return (self.start + e * x, e * dx + de * x, e * ddx + 2 * de * dx + dde * x)
