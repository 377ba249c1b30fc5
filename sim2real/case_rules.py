"""The benchmark's rules for a fair case, judged on the planted truth and a clean twin log.

A case is a fair test of a diagnosis only if its planted effect can be seen at all. The rules
use the plant's own nominal model and the case's clean twin (same seed, same nuisances, no
effect), never the diagnosis:

  detectable   a single effect is kept only if, on some joint, the held-out gap of its log
               (RMS of logged torque minus the nominal inverse dynamics, after the 8 Hz
               zero-phase analysis band, on the last 30% of the log) is at least
               DETECTABLE_RATIO x the same joint's gap on the clean twin (the residual floor);
               the issue's own standard is "a delay and an encoder offset near 3x the residual
               floor are both found"
  multi-effect each effect beside the friction on every joint is kept only if its own signature
               (the case's residual minus that of the same log without it) reaches
               DETECTABLE_RATIO x the clean twin's floor on some joint
  saturation   a drive saturates at its command's peaks: a limit is drawn as the quantile of
               the clean twin's |command| that it would clip a CLIP_TARGET fraction of, and the
               case is kept only if the closed loop (whose command winds up while clipped)
               then clips between CLIP_BOUNDS of the samples

A draw that breaks a rule is drawn again (magnitude and location, from the case's own seeded
stream), up to REDRAWS times, then another effect is drawn; the number of redraws is reported
with each case. An experiment on which no effect can be made fair in 4 x REDRAWS draws (a
weak excitation under heavy noise) is replaced by a new one, up to EXPERIMENTS times.
"""

from __future__ import annotations

import numpy as np
from scipy import signal


class NoFairCase(RuntimeError):
    """No draw on this experiment passes the rules: the case needs another experiment."""

DETECTABLE_RATIO = 3.0
CLIP_TARGET = (0.03, 0.15)     # fraction of the clean command's samples above the drawn limit
CLIP_BOUNDS = (0.02, 0.25)     # fraction of the case's own command samples at the limit
REDRAWS = 6                    # redraws of one effect before another effect is drawn
EXPERIMENTS = 3                # experiments (excitation and nuisances) tried per case
CUTOFF = 8.0                   # [Hz] the band the issue states the residual floor in
HOLDOUT = 0.3                  # the log's tail on which gaps are compared
SKIP = 1.0                     # [s] the start-up ramp, left out
RATE = 1000.0                  # [Hz] uniform grid the log is put on
STRIDE = 5                     # inverse dynamics at every 5th grid sample (200 Hz)
EDGE = 0.5                     # [s] left out at the end: the zero-phase filter's transient
# [N·m] the smallest floor a gap is compared with: a joint stuck on its dry friction all along
# has no residual at all, and a gap below the best clean floor the issue measured
# (0.006-0.009 N·m) is not one a diagnosis can be asked to see
MIN_FLOOR = 0.005
SLIDING = 0.02                 # [rad/s] a joint faster than this slides on its dry friction


def gaps(t, q, tau, inverse_dynamics, coulomb=None) -> np.ndarray:
    """Per joint, the held-out RMS [N·m] of `residual`."""
    return rms(residual(t, q, tau, inverse_dynamics, coulomb))


def rms(r: np.ndarray) -> np.ndarray:
    return np.sqrt(np.mean(np.asarray(r) ** 2, axis=0))


def residual(t, q, tau, inverse_dynamics, coulomb=None) -> np.ndarray:
    """On the held-out tail (samples, n): tau - ID(q, dq, ddq) [N·m] after the analysis band.
    t (N,) [s], possibly jittered with dropped samples; q, tau (N, n); `inverse_dynamics(q, dq,
    ddq)` the plant's nominal model, (n,) -> (n,); coulomb (n,) [N·m] the nominal model's dry
    friction: F·sign(dq) while sliding, any torque within ±F while stuck (the friction cone),
    so a stuck joint's residual is what lies beyond ±F."""
    t = np.asarray(t, float)
    grid = np.arange(t[0], t[-1], 1.0 / RATE)
    qs = np.column_stack([np.interp(grid, t, c) for c in np.asarray(q, float).T])
    ts = np.column_stack([np.interp(grid, t, c) for c in np.asarray(tau, float).T])
    sos = signal.butter(4, CUTOFF, fs=RATE, output="sos")
    qf, tf = signal.sosfiltfilt(sos, qs, axis=0), signal.sosfiltfilt(sos, ts, axis=0)
    dq = np.gradient(qf, 1.0 / RATE, axis=0)
    ddq = np.gradient(dq, 1.0 / RATE, axis=0)
    start = max(int((SKIP + (1 - HOLDOUT) * (grid[-1] - grid[0] - SKIP)) * RATE),
                int(SKIP * RATE))
    take = np.arange(start, len(grid) - int(EDGE * RATE), STRIDE)
    r = np.array([tf[k] - inverse_dynamics(qf[k], dq[k], ddq[k]) for k in take])
    if coulomb is not None and np.any(coulomb):
        f = np.asarray(coulomb, float)
        v = dq[take]
        r = np.where(np.abs(v) > SLIDING, r - f * np.sign(v), r - np.clip(r, -f, f))
    return r


def detectability(gap: np.ndarray, floor: np.ndarray) -> float:
    """The largest per-joint ratio of a case's held-out gap to its clean twin's."""
    return float(np.max(np.asarray(gap) / np.maximum(np.asarray(floor), MIN_FLOOR)))


def saturation_limit(clean_command: np.ndarray, rng: np.random.Generator) -> float:
    """A limit [N·m] at the clean command's peaks: it clips a CLIP_TARGET fraction of them."""
    return float(np.quantile(np.abs(clean_command), 1.0 - rng.uniform(*CLIP_TARGET)))


def clipped_fraction(command: np.ndarray, limit: float) -> float:
    """Fraction of the logged command's samples at or beyond the drive's limit."""
    return float(np.mean(np.abs(command) >= limit * (1 - 1e-6)))


def clip_ok(command: np.ndarray, limit: float) -> bool:
    lo, hi = CLIP_BOUNDS
    return lo <= clipped_fraction(command, limit) <= hi
