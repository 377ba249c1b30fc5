"""Actuation delay: the drives apply the commanded torque d seconds late, on every joint.

r(t) = tau(t) - tau(t - d); the delay is found by a search over d on the log-rate torque.
"""

from __future__ import annotations

import numpy as np

from .base import Candidate, Fit, weighted_sse

MAX_DELAY = 0.04  # [s]


def shifted(fine, t, delay):
    """The log-rate torque `fine.tau` delayed by `delay` [s], sampled at times t."""
    return np.column_stack([np.interp(t - delay, fine.t, fine.tau[:, j])
                            for j in range(fine.tau.shape[1])])


def candidates(ctx):
    t = ctx.data.t
    tau = ctx.data.tau

    def fitter(r, ctx):
        best = None
        step = 1.0 / ctx.fine.rate
        for d in np.arange(step, MAX_DELAY + 1e-12, step):
            pred = tau - shifted(ctx.fine, t, d)
            sse = weighted_sse(r - pred, ctx.weights, ctx.train)
            if best is None or sse < best[0]:
                best = (sse, d, pred)
        return Fit({"delay": float(best[1])}, best[2], 1)

    return [Candidate("actuation_delay", None, None, fitter)]
