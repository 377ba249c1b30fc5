"""Joint-local torque effects: friction, armature (reflected rotor inertia), torque saturation.

Their residual lives on one joint only:
  joint_friction     r_j = Fc+·max(s, 0) + Fc-·min(s, 0) + Fv·dq_j,  s = tanh(dq_j / v0)
                     (Coulomb levels per direction, since real friction is rarely symmetric,
                     and the transition velocity v0 fitted)
  armature           r_j = Ia·ddq_j
  torque_saturation  r_j = tau_j - clip(tau_j, ±tau_max)   (tau is the commanded torque)
The nonlinear regressors are computed at the log rate from lightly filtered signals and then
filtered like the residual.
"""

from __future__ import annotations

import numpy as np

from .base import Candidate, Fit, bounded_search, linear_candidate, linear_fit, weighted_sse

V0_RANGE = (0.002, 0.3)   # [rad/s] transition velocities of the Coulomb term tried


def friction_torque(dq, coulomb, viscous, v0=0.02, coulomb_neg=None):
    """Friction torque [N·m] opposing motion, for the simulation and the regressor alike."""
    s = np.tanh(np.asarray(dq) / v0)
    neg = coulomb if coulomb_neg is None else coulomb_neg
    return coulomb * np.maximum(s, 0) + neg * np.minimum(s, 0) + viscous * np.asarray(dq)


def _friction(ctx, j, name):
    v_fine = ctx.fine_signal("dq_light", j)
    dq = ctx.data.dq[:, j]
    lower = [0.0, 0.0, 0.0]

    def phi_for(v0):
        s = np.tanh(v_fine / v0)
        out = np.zeros((ctx.n, len(ctx.idx), 3))
        out[:, j, 0] = ctx.like_data(np.maximum(s, 0.0))
        out[:, j, 1] = ctx.like_data(np.minimum(s, 0.0))
        out[:, j, 2] = dq
        return out

    def fitter(r, ctx, warm=None):
        def sse(v0):
            _, pred = linear_fit(phi_for(v0), r, ctx.weights, ctx.train, lower)
            return weighted_sse(r - pred, ctx.weights, ctx.train)
        if warm:
            v0 = warm[0]
        else:
            v0 = bounded_search(sse, *V0_RANGE, grid=8)
        theta, pred = linear_fit(phi_for(v0), r, ctx.weights, ctx.train, lower)
        params = {"coulomb": float(0.5 * (theta[0] + theta[1])), "coulomb_pos": float(theta[0]),
                  "coulomb_neg": float(theta[1]), "viscous": float(theta[2]),
                  "transition_velocity": float(v0)}
        return Fit(params, pred, 4, (v0,))

    return Candidate("joint_friction", name, None, fitter)


def _armature(ctx, j, name):
    return linear_candidate("armature", name, None,
                            lambda: ctx.joint_column(j, ctx.data.ddq[:, j]),
                            lambda th: {"inertia": float(th[0])}, lower=[0.0])


def _saturation(ctx, j, name):
    # clip the raw log-rate torque, then filter like the residual: the drive clips the raw
    # command (which chatters once the joint saturates), and clipping does not commute with
    # the filter
    tau = ctx.fine_signal("tau_raw", j)
    mag = np.abs(tau)
    top = float(np.quantile(mag, 0.9995))

    def predict(limit):
        pred = np.zeros((ctx.n, len(ctx.idx)))
        pred[:, j] = ctx.like_data(tau - np.clip(tau, -limit, limit))
        return pred

    def fitter(r, ctx, warm=None):
        def sse(limit):
            return weighted_sse(r - predict(limit), ctx.weights, ctx.train)
        lo = max(float(np.quantile(mag, 0.05)), 1e-3)
        if top <= lo:
            return None
        limit = bounded_search(sse, lo, top, grid=16, log_scale=False,
                               warm=warm[0] if warm else None)
        return Fit({"limit": limit}, predict(limit), 1, (limit,))

    return Candidate("torque_saturation", name, None, fitter)


def candidates(ctx):
    out = []
    for j, name in enumerate(ctx.names):
        out += [_friction(ctx, j, name), _armature(ctx, j, name), _saturation(ctx, j, name)]
    return out
