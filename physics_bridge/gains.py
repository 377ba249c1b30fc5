"""PD gains for any arm: critically damped per joint, inside the stability bound of the step.

Both engines step a PD law semi-implicitly (the torque is computed from the state at the start
of the step). Gains kp_i = w^2 m_i and kd_i = 2 w m_i, with m_i the diagonal of M(home) plus
armature, give each joint on its own a critically damped response at bandwidth w. Coupled
through M(q), the step of length h is stable only if

    lam (w^2 h^2 + 4 w h) < 4,    lam = max over q near home of lambda_max(M(q)^-1 diag(m)),

and lam is large where joints are coaxial (a singular home: the xArm7's zero pose reaches
lam = 27, beyond the 24.75 that w = 40 rad/s allows at 1 ms). `stable_gains` takes w as the
target bandwidth, or less where the bound requires it. The margin lies in lam, the worst of 32
poses within 0.3 rad of home on every joint at once (wider than the battery's 0.25 rad
multi-sine): the iiwa reaches 21.8 there against 9.7 at home.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["BANDWIDTH", "SAFETY", "Gains", "coupling", "max_bandwidth", "stable_gains"]

# [rad/s]: about five times the fastest motion asked of the arms (the battery's multi-sine
# reaches 1.2 Hz), fast enough to track it, slow enough for 1 ms and 2 ms steps
BANDWIDTH = 40.0
SAFETY = 1.0          # fraction of the stability bound the gains may use
NEAR_POSES = 32       # poses within NEAR_RANGE of home over which lam is taken
NEAR_RANGE = 0.3      # [rad]


@dataclass(frozen=True)
class Gains:
    """kp [N·m/rad], kd [N·m·s/rad] per joint; omega the bandwidth used, omega_max the largest
    stable one at dt [s]; lam the coupling factor of the module doc."""

    kp: np.ndarray
    kd: np.ndarray
    omega: float
    omega_max: float
    lam: float
    dt: float

    @property
    def limited(self) -> bool:
        """True when the stability bound, not the target bandwidth, set omega."""
        return self.omega < BANDWIDTH


def coupling(engine, m: np.ndarray, poses) -> float:
    """lam = max over poses of lambda_max(M(q)^-1 diag(m)), M with armature."""
    lam = 0.0
    for q in poses:
        mass = engine.mass_matrix(q) + np.diag(engine.model.armature)
        eig = np.linalg.eigvals(np.linalg.solve(mass, np.diag(m))).real
        lam = max(lam, float(eig.max()))
    return lam


def max_bandwidth(lam: float, dt: float, safety: float = SAFETY) -> float:
    """The largest w with lam (w^2 dt^2 + 4 w dt) <= 4 safety."""
    return float((2.0 / dt) * (np.sqrt(1.0 + safety / max(lam, 1e-12)) - 1.0))


def near_poses(engine, home: np.ndarray, n: int = NEAR_POSES, seed: int = 0) -> list:
    rng = np.random.default_rng(seed)
    lo, hi = engine.model.lower, engine.model.upper
    return [home] + [np.clip(home + rng.uniform(-NEAR_RANGE, NEAR_RANGE, home.size), lo, hi)
                     for _ in range(n)]


def stable_gains(engine, home, dt: float, bandwidth: float = BANDWIDTH) -> Gains:
    """Critically damped gains from diag M(home) (module doc), at `bandwidth` or the largest
    stable bandwidth at dt when that is lower."""
    home = np.asarray(home, dtype=float)
    m = np.diag(engine.mass_matrix(home)) + engine.model.armature
    lam = coupling(engine, m, near_poses(engine, home))
    omega_max = max_bandwidth(lam, dt)
    omega = min(float(bandwidth), omega_max)
    return Gains(m * omega ** 2, 2.0 * m * omega, omega, omega_max, lam, float(dt))
