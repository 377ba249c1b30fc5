"""Joint-local torque effects: friction, armature (reflected rotor inertia), torque saturation.

Their residual lives on one joint only:
  joint_friction     r_j = Fc·tanh(dq_j/v0) + Fv·dq_j
  armature           r_j = Ia·ddq_j
  torque_saturation  r_j = tau_j - clip(tau_j, ±tau_max)   (tau is the commanded torque)
"""

from __future__ import annotations

import numpy as np

from ..signals import lowpass
from .base import Candidate, Fit, linear_candidate, weighted_sse

V0 = 0.02  # [rad/s] smoothing velocity of the Coulomb term


def friction_torque(dq, coulomb, viscous):
    """Friction torque [N·m] opposing motion, for the simulation and the regressor alike."""
    return coulomb * np.tanh(np.asarray(dq) / V0) + viscous * np.asarray(dq)


def _friction(ctx, j, name):
    dq = ctx.data.dq[:, j]

    def phi():
        out = np.zeros((ctx.n, len(ctx.idx), 2))
        out[:, j, 0] = np.tanh(dq / V0)
        out[:, j, 1] = dq
        return out

    return linear_candidate("joint_friction", name, None, phi,
                            lambda th: {"coulomb": float(th[0]), "viscous": float(th[1])},
                            lower=[0.0, 0.0])


def _armature(ctx, j, name):
    return linear_candidate("armature", name, None,
                            lambda: ctx.joint_column(j, ctx.data.ddq[:, j]),
                            lambda th: {"inertia": float(th[0])}, lower=[0.0])


def _saturation(ctx, j, name):
    # clip the raw log-rate torque, then filter like the residual: the drive clips the raw
    # command (which chatters once the joint saturates), and clipping does not commute with
    # the filter
    tau = ctx.tau_raw[:, j]
    step = int(round(ctx.fine.rate / ctx.data.rate))
    offset = int(round((ctx.data.t[0] - ctx.fine.t[0]) * ctx.fine.rate))
    take = slice(offset, offset + step * ctx.n, step)

    def fitter(r, ctx):
        mag = np.abs(tau[take][ctx.train])
        best = None
        for qtl in np.linspace(0.02, 0.995, 90):
            s = float(np.quantile(mag, qtl))
            pred = np.zeros_like(r)
            excess = tau - np.clip(tau, -s, s)
            pred[:, j] = lowpass(excess, ctx.fine.cutoff, ctx.fine.rate)[take]
            sse = weighted_sse(r - pred, ctx.weights, ctx.train)
            if best is None or sse < best[0]:
                best = (sse, s, pred)
        return Fit({"limit": best[1]}, best[2], 1)

    return Candidate("torque_saturation", name, None, fitter)


def candidates(ctx):
    out = []
    for j, name in enumerate(ctx.names):
        out += [_friction(ctx, j, name), _armature(ctx, j, name), _saturation(ctx, j, name)]
    return out
