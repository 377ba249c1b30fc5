"""Signal conditioning for identification: resampling jittered logs onto a uniform grid and
zero-phase low-pass filtering and differentiation.

The same zero-phase filter is applied to positions and torques so that the dynamics equation
tau = f(q, dq, ddq) stays consistent after filtering; logged velocities are never used for the
dynamics because real drives filter them with lag.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import signal

from .log_io import LogError, TrajectoryLog


@dataclass(frozen=True)
class Conditioned:
    """Uniformly sampled, filtered signals. t (N,) [s]; q, dq, ddq, tau (N, n_logged);
    rate [Hz]; tau_raw is the resampled torque before filtering (for delay shifts)."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    rate: float
    cutoff: float

    def decimate(self, factor: int) -> Conditioned:
        s = slice(None, None, max(1, int(factor)))
        return Conditioned(self.t[s], self.q[s], self.dq[s], self.ddq[s], self.tau[s],
                           self.rate / max(1, int(factor)), self.cutoff)


def resample(trajectory: TrajectoryLog, rate: float | None = None):
    """(t, q, tau) on a uniform grid at `rate` [Hz] (default: 1 / median step), by linear
    interpolation; jittered and dropped samples are absorbed here."""
    t = trajectory.time
    med = float(np.median(np.diff(t)))
    rate = rate or round(1.0 / med)
    grid = np.arange(t[0], t[-1], 1.0 / rate)
    q = np.column_stack([np.interp(grid, t, trajectory.q[:, i]) for i in range(trajectory.q.shape[1])])
    tau = np.column_stack([np.interp(grid, t, trajectory.tau[:, i])
                           for i in range(trajectory.tau.shape[1])])
    return grid, q, tau, float(rate)


def lowpass(x: np.ndarray, cutoff: float, rate: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0."""
    nyq = 0.5 * rate
    if cutoff >= nyq:
        return x.copy()
    b, a = signal.butter(order, cutoff / nyq)
    return signal.filtfilt(b, a, x, axis=0, padtype="odd", padlen=min(3 * max(len(a), len(b)) * 20, len(x) - 1))


def differentiate(q: np.ndarray, rate: float):
    """(dq, ddq) by central differences of an already smooth signal."""
    dq = np.gradient(q, 1.0 / rate, axis=0)
    ddq = np.gradient(dq, 1.0 / rate, axis=0)
    return dq, ddq


def condition(trajectory: TrajectoryLog, cutoff: float = 8.0, rate: float | None = None) -> Conditioned:
    """Resample, low-pass q and tau identically, and differentiate q twice."""
    t, q, tau, rate = resample(trajectory, rate)
    if len(t) < 50:
        raise LogError(f"only {len(t)} samples after resampling; the log is too short")
    qf = lowpass(q, cutoff, rate)
    tf = lowpass(tau, cutoff, rate)
    dq, ddq = differentiate(qf, rate)
    return Conditioned(t, qf, dq, ddq, tf, rate, cutoff)


def condition_like(q: np.ndarray, c: Conditioned):
    """Filter and differentiate a modified position signal exactly as `condition` did."""
    qf = lowpass(q, c.cutoff, c.rate)
    dq, ddq = differentiate(qf, c.rate)
    return qf, dq, ddq


def velocity_lag(trajectory: TrajectoryLog, c: Conditioned) -> float | None:
    """Lag [s] of the logged dq behind the derivative of q (None without dq)."""
    if trajectory.dq is None:
        return None
    dq_log = np.column_stack([np.interp(c.t, trajectory.time, trajectory.dq[:, i])
                              for i in range(trajectory.dq.shape[1])])
    dq_log = lowpass(dq_log, c.cutoff, c.rate)
    best, best_err = 0, np.inf
    for lag in range(int(0.05 * c.rate)):
        a = c.dq[: len(c.dq) - lag] if lag else c.dq
        b = dq_log[lag:]
        err = float(np.mean((a - b) ** 2))
        if err < best_err:
            best, best_err = lag, err
    return best / c.rate
