"""Actuation delay: the drives apply the commanded torque d seconds late, on every joint.

r(t) = tau(t - d0) - tau(t - d0 - d), with tau the filtered log-rate torque and d0 the
sub-sample alignment per joint that the nominal residual already uses (see `diagnose.align`);
d is searched continuously (grid, then Brent). The reported delay is the total, d + the
alignment's median over the joints.
"""

from __future__ import annotations

import numpy as np

from .base import Candidate, Fit, bounded_search, weighted_sse

MAX_DELAY = 0.04  # [s]
# A drive applies a sampled command through a hold, which alone lags it by half a sample; every
# log carries that, and so does the velocity the analysis derives from q. A total delay under
# half of the log's sample period is therefore the log's own timing, not an actuation delay
# (beside a UR5 elbow's 2 N·m·s/rad viscous friction, a 0.37 ms "delay" took up the timing of
# that friction's velocity and removed 41% of what it left). Such a fit rests on a bound.
MIN_DELAY_SAMPLES = 0.5


def shifted(fine, t, delay, cols=None):
    """The filtered log-rate torque `fine.tau` delayed by `delay` [s] (one for every column, or
    one per column), sampled at times t."""
    cols = list(range(fine.tau.shape[1]) if cols is None else cols)
    per_col = np.broadcast_to(np.asarray(delay, dtype=float), (len(cols),))
    return np.column_stack([np.interp(t - d, fine.t, fine.tau[:, j])
                            for d, j in zip(per_col.tolist(), cols)])


def candidates(ctx):
    t = ctx.data.t
    # the per-joint alignment the residual uses; a delay adds the same d to every joint, and
    # the reported total takes the alignment's typical (median) value
    d0 = ctx.cache.get("alignment_per_joint", 0.0)
    d0_typical = ctx.cache.get("alignment", 0.0)
    exact = ctx.cache.get("residual_at_shift")
    if exact is not None:
        # the change of the nominal residual itself: where the model has dry friction, a
        # stuck joint's friction holds the delayed torque's difference too, and a prediction
        # that ignores it (the torque difference alone) puts a residual where there is none
        # (the xArm6's 1 N·m friction holds its joints a large part of the time)
        base = exact(d0)

        def predict(d):
            return base - exact(d0 + d)
    else:
        base = shifted(ctx.fine, t, d0, ctx.fine_cols)

        def predict(d):
            return base - shifted(ctx.fine, t, d0 + d, ctx.fine_cols)

    def fitter(r, ctx, warm=None):
        step = 1.0 / ctx.fine.rate
        d = bounded_search(lambda d: weighted_sse(r - predict(d), ctx.weights, ctx.train),
                           0.25 * step, MAX_DELAY, grid=int(MAX_DELAY / step) // 2 + 2,
                           log_scale=True, warm=warm[0] if warm else None)
        short = d0_typical + d < MIN_DELAY_SAMPLES * step
        return Fit({"delay": float(d0_typical + d), "beyond_alignment": float(d)}, predict(d), 1,
                   (d,),
                   through_own=exact is not None,
                   bound=f"a delay under {MIN_DELAY_SAMPLES:g} of the log's sample period"
                   if short else None)

    return [Candidate("actuation_delay", None, None, fitter)]
