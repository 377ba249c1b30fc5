"""Signal conditioning for identification: resampling jittered logs onto a uniform grid,
zero-phase low-pass filtering and differentiation.

The same zero-phase filter is applied to positions and torques so that the dynamics equation
tau = f(q, dq, ddq) stays consistent after filtering; logged velocities are never used for the
dynamics because real drives filter them with lag. Regressors that are nonlinear in the signals
(friction, clipping, backlash) are computed at the log rate on lightly filtered signals and then
go through the same analysis filter (`Conditioned.like_data`), because a nonlinearity and a
filter do not commute.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import signal

from .log_io import LogError, TrajectoryLog

MAX_RATE = 1000.0     # [Hz] faster logs are averaged down to this rate first
LIGHT_CUTOFF = 40.0   # [Hz] light filter for the log-rate signals the regressors start from


@dataclass(frozen=True)
class Conditioned:
    """Uniformly sampled signals at `rate` [Hz]. t (N,) [s]; q, dq, ddq, tau (N, n_logged)
    after the zero-phase low-pass at `cutoff` [Hz]; tau_raw: resampled torque before any
    filter; tau_light, dq_light: torque and velocity after the light (40 Hz) filter."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    rate: float
    cutoff: float
    tau_raw: np.ndarray | None = None
    tau_light: np.ndarray | None = None
    dq_light: np.ndarray | None = None

    def decimate(self, factor: int, start: int = 0, stop: int | None = None) -> Analysis:
        """The analysis grid: every `factor`-th sample from `start` to `stop`."""
        factor = max(1, int(factor))
        s = slice(start, stop, factor)
        return Analysis(self.t[s], self.q[s], self.dq[s], self.ddq[s], self.tau[s],
                        self.rate / factor, self.cutoff, s)

    def like_data(self, x: np.ndarray, grid: Analysis, derivatives: bool = False):
        """A log-rate signal filtered like q and tau and sampled on the analysis grid; with
        `derivatives`, (x, dx, ddx) differentiated like q."""
        # copies of the grid's samples: a strided view would keep the whole log-rate array
        # alive in every cache that holds a regressor (a 10-minute log's play states: GBs)
        xf = lowpass(x, self.cutoff, self.rate)
        if not derivatives:
            return xf[grid.take].copy()
        dx, ddx = differentiate(xf, self.rate)
        return xf[grid.take].copy(), dx[grid.take].copy(), ddx[grid.take].copy()


@dataclass(frozen=True)
class Analysis:
    """The analysis grid: conditioned signals at `rate` [Hz]; `take` selects them from the log
    rate arrays of the `Conditioned` they came from."""

    t: np.ndarray
    q: np.ndarray
    dq: np.ndarray
    ddq: np.ndarray
    tau: np.ndarray
    rate: float
    cutoff: float
    take: slice

    def columns(self, cols) -> Analysis:
        """The same grid with only the joints `cols` (indices into the logged joints)."""
        return Analysis(self.t, self.q[:, cols], self.dq[:, cols], self.ddq[:, cols],
                        self.tau[:, cols], self.rate, self.cutoff, self.take)


def _bin_average(t, x, rate):
    """Average samples into bins of 1/rate: the anti-alias step before resampling fast logs."""
    edges = np.arange(t[0], t[-1] + 1.0 / rate, 1.0 / rate)
    idx = np.searchsorted(t, edges)
    idx = idx[idx < len(t)]
    sums = np.add.reduceat(x, idx, axis=0)
    counts = np.diff(np.append(idx, len(t)))[:, None]
    return np.add.reduceat(t, idx) / counts[:, 0], sums / counts


def resample(trajectory: TrajectoryLog, rate: float | None = None):
    """(t, q, tau, rate) on a uniform grid at `rate` [Hz] (default: 1 / median step, at most
    MAX_RATE), by linear interpolation; jittered and dropped samples are absorbed here. A log
    faster than the grid (1.2 x) is first averaged down to it."""
    t, q, tau = trajectory.time, trajectory.q, trajectory.tau
    med = float(np.median(np.diff(t)))
    native = 1.0 / med
    top = MAX_RATE if rate is None else min(float(rate), MAX_RATE)
    if native > 1.2 * top:
        t, both = _bin_average(t, np.hstack([q, tau]), top)
        q, tau = both[:, :q.shape[1]], both[:, q.shape[1]:]
        native = top
    rate = float(rate or round(native))
    grid = np.arange(t[0], t[-1], 1.0 / rate)
    qi = np.column_stack([np.interp(grid, t, q[:, i]) for i in range(q.shape[1])])
    ti = np.column_stack([np.interp(grid, t, tau[:, i]) for i in range(tau.shape[1])])
    return grid, qi, ti, rate


@lru_cache(maxsize=32)
def _butter(order: int, wn: float) -> np.ndarray:
    return signal.butter(order, wn, output="sos")


def lowpass(x: np.ndarray, cutoff: float, rate: float, order: int = 4) -> np.ndarray:
    """Zero-phase Butterworth low-pass along axis 0 (second-order sections)."""
    nyq = 0.5 * rate
    if cutoff >= nyq:
        return np.array(x, dtype=float, copy=True)
    sos = _butter(order, float(cutoff / nyq))
    return signal.sosfiltfilt(sos, x, axis=0, padtype="odd",
                              padlen=min(int(3 * rate / cutoff), len(x) - 1))


def differentiate(q: np.ndarray, rate: float):
    """(dq, ddq) by central differences of an already smooth signal."""
    dq = np.gradient(q, 1.0 / rate, axis=0)
    ddq = np.gradient(dq, 1.0 / rate, axis=0)
    return dq, ddq


def condition(trajectory: TrajectoryLog, cutoff: float = 8.0, rate: float | None = None) -> Conditioned:
    """Resample, low-pass q and tau identically, differentiate q twice; keep the raw and the
    lightly filtered log-rate torque and velocity for nonlinear regressors."""
    t, q, tau, rate = resample(trajectory, rate)
    if len(t) < 50:
        raise LogError(f"only {len(t)} samples after resampling; the log is too short")
    if rate < 2.5 * cutoff:
        raise LogError(f"the log's rate ({rate:.0f} Hz) is below 2.5x the analysis cut-off "
                       f"({cutoff} Hz); log at least {2.5 * cutoff:.0f} Hz")
    qf = lowpass(q, cutoff, rate)
    tf = lowpass(tau, cutoff, rate)
    dq, ddq = differentiate(qf, rate)
    light = min(LIGHT_CUTOFF, 0.4 * rate)
    dq_light = np.gradient(lowpass(q, light, rate), 1.0 / rate, axis=0)
    return Conditioned(t, qf, dq, ddq, tf, rate, cutoff, tau, lowpass(tau, light, rate),
                       dq_light)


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
