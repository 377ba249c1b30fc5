"""Effects that make the encoder read something other than the link position.

With the link at q_l and the encoder at q_m = q_l + theta·u(t), the torque that moved the link
is ID(q_m - theta·u), so the residual is r ≈ theta·Phi with
Phi = [ID(q_m - delta·u) - ID(q_m)] / delta, where u, du, ddu are filtered and differentiated
exactly like q (the filter is linear). To first order
Phi = -(dID/dq_j·u + dID/ddq_j·du + M[:, j]·ddu), so two inverse-dynamics passes per joint
and one mass-matrix pass serve every u.
  encoder_offset    u = 1                       theta = offset [rad]
  joint_elasticity  u = lag_T(tau_j)            theta = 1/k [rad/(N·m)]
  backlash          u = lag_T(tanh(tau_j / band))  theta = width/2 [rad], T take-up time
"""

from __future__ import annotations

import numpy as np
from scipy import signal

from ..signals import differentiate, lowpass
from .base import Candidate, Fit, linear_candidate, linear_fit

BANDS = (0.03, 0.06, 0.12, 0.25, 0.5, 1.0)  # backlash bands tried, x the joint's RMS torque
TAKE_UP = (0.0, 0.005, 0.01, 0.02)          # [s] time constants of taking up the play


def _partials(ctx, j):
    """(dID/dq_j, dID/ddq_j, dID/dddq_j) at every sample, each (N, n_logged); numerical in q
    and dq, exact (the mass matrix column) in ddq."""
    key = ("partials", j)
    if key not in ctx._cache:
        jj = ctx.idx[j]
        base = ctx.base_id()
        Q = ctx.Q.copy()
        Q[:, jj] += 1e-4
        dq_ = (ctx.inverse_dynamics(Q=Q) - base) / 1e-4
        DQ = ctx.DQ.copy()
        DQ[:, jj] += 1e-3
        ddq_ = (ctx.inverse_dynamics(DQ=DQ) - base) / 1e-3
        if "mass" not in ctx._cache:
            ctx._cache["mass"] = np.array([ctx.engine.mass_matrix(q) for q in ctx.Q])
        m_col = ctx._cache["mass"][:, ctx.idx, jj]
        ctx._cache[key] = (dq_, ddq_, m_col)
    return ctx._cache[key]


def _phi_shift(ctx, j, u, du, ddu):
    """Regressor of the position correction q_l = q_m - theta·u on logged joint j:
    ID(q_m - theta·u) - ID(q_m) ≈ theta·Phi (first order)."""
    a, b, c = _partials(ctx, j)
    return -(a * u[:, None] + b * du[:, None] + c * ddu[:, None])[:, :, None]


def _derived(ctx, u_fine):
    """u filtered and differentiated like q, then taken at the analysis rate."""
    f = ctx.fine
    uf = lowpass(u_fine, f.cutoff, f.rate)
    du, ddu = differentiate(uf, f.rate)
    step = int(round(f.rate / ctx.data.rate))
    offset = int(round((ctx.data.t[0] - f.t[0]) * f.rate))
    take = slice(offset, offset + step * ctx.n, step)
    return uf[take], du[take], ddu[take]


def candidates(ctx):
    out = []
    for j, name in enumerate(ctx.names):
        ones = np.ones(ctx.n)
        zeros = np.zeros(ctx.n)
        out.append(linear_candidate(
            "encoder_offset", name, None,
            lambda j=j, ones=ones, zeros=zeros: _phi_shift(ctx, j, ones, zeros, zeros),
            lambda th: {"offset": float(th[0])}))
        tau_f = ctx.tau_light[:, j]
        out.append(_elasticity(ctx, j, name, tau_f))
        out.append(_backlash(ctx, j, name, tau_f))
    return out


def _lagged(u, lag, rate):
    """First-order lag with time constant `lag` [s], started at rest on u[0]."""
    if lag <= 0:
        return u
    a = np.exp(-1.0 / (lag * rate))
    return signal.lfilter([1 - a], [1, -a], u, zi=[a * u[0]])[0]


def _best_of(phis, r, ctx):
    best = None
    for key, phi in phis:
        theta, pred = linear_fit(phi, r, ctx.weights, ctx.train, [0.0], None)
        sse = float((((r - pred)[ctx.train] ** 2) * ctx.weights).sum())
        if best is None or sse < best[0]:
            best = (sse, key, theta, pred)
    return best[1:]


def _elasticity(ctx, j, name, tau_f):
    holder = {}

    def fitter(r, ctx):
        if "phis" not in holder:
            holder["phis"] = [(lag, _phi_shift(ctx, j, *_derived(
                ctx, _lagged(tau_f, lag, ctx.fine.rate)))) for lag in TAKE_UP]
        lag, theta, pred = _best_of(holder["phis"], r, ctx)
        c = float(theta[0])
        return Fit({"stiffness": 1.0 / c if c > 0 else float("inf"), "compliance": c,
                    "take_up_time": float(lag)}, pred, 2)

    return Candidate("joint_elasticity", name, None, fitter)


def _backlash(ctx, j, name, tau_f):
    holder = {}

    def fitter(r, ctx):
        if "phis" not in holder:
            holder["phis"] = []
            for frac in BANDS:
                band = frac * ctx.scale[j]
                u = np.tanh(tau_f / band)
                for lag in TAKE_UP:  # the motor side needs time to cross the play
                    v = _lagged(u, lag, ctx.fine.rate)
                    holder["phis"].append(((band, lag), _phi_shift(ctx, j, *_derived(ctx, v))))
        (band, lag), theta, pred = _best_of(holder["phis"], r, ctx)
        return Fit({"width": float(2 * theta[0]), "band": float(band),
                    "take_up_time": float(lag)}, pred, 3)

    return Candidate("backlash", name, None, fitter)
