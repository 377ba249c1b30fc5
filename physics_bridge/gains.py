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


def coupling(engine, m: np.ndarray, poses, armature: bool = True) -> float:
    """lam = max over poses of lambda_max(M(q)^-1 diag(m)), M with armature (or without)."""
    lam = 0.0
    for q in poses:
        mass = engine.mass_matrix(q)
        if armature:
            mass = mass + np.diag(engine.model.armature)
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


def _step_load(omega, dt: float):
    """w^2 h^2 + 4 w h, the factor of the stability bound (module doc)."""
    return omega ** 2 * dt ** 2 + 4.0 * omega * dt


def stable_gains(engine, home, dt: float, bandwidth: float = BANDWIDTH,
                 without_armature: bool = False) -> Gains:
    """Critically damped gains from diag M(home) (module doc), at `bandwidth` or the largest
    stable bandwidth at dt when that is lower. `without_armature`: the gains must also hold
    where armature is not simulated (PyBullet), so a joint whose armature outweighs its rigid
    inertia gets a lower bandwidth of its own, inside the rigid robot's stability bound; the
    other joints keep theirs."""
    home = np.asarray(home, dtype=float)
    rigid = np.diag(engine.mass_matrix(home))
    m = rigid + engine.model.armature
    poses = near_poses(engine, home)
    lam = coupling(engine, m, poses)
    omega_max = max_bandwidth(lam, dt)
    omega = min(float(bandwidth), omega_max)
    per_joint = np.full(m.size, omega)
    if without_armature and np.any(engine.model.armature > 0):
        # the step's load per joint, g_i = m_i (w_i^2 h^2 + 4 w_i h): the design's, capped at
        # what the rigid robot bears at its own stability bound; as lambda_max(M^-1 diag(g))
        # grows with every g_i, both bounds then hold
        omega_rigid = max_bandwidth(coupling(engine, rigid, poses, armature=False), dt)
        load = np.minimum(m * _step_load(omega, dt), rigid * _step_load(omega_rigid, dt))
        per_joint = np.minimum(omega, (2.0 / dt) * (np.sqrt(1.0 + load / (4.0 * m)) - 1.0))
    return Gains(m * per_joint ** 2, 2.0 * m * per_joint, omega, omega_max, lam, float(dt))
