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


STICK_VELOCITY = 0.02   # [rad/s] below this a joint with dry friction may be stuck


def stick_slip(ctx, j, v_stick: float = STICK_VELOCITY):
    """(slide, hold) of fitted joint j on the analysis grid: the direction a dry friction
    opposes while the joint slides (in [-1, 1]) and the share of the time it is stuck (in
    [0, 1]); told apart at the log rate from the lightly filtered velocity, then filtered like
    the data."""
    return ctx.cached(("stick_slip", j, v_stick),
                      lambda: stick_slip_at(ctx, ctx.fine_signal("dq_light", j), v_stick))


def stick_slip_at(ctx, v: np.ndarray, v_stick: float = STICK_VELOCITY):
    """(slide, hold) of a joint moving at the log-rate velocity `v`, as `stick_slip`."""
    share = np.clip(np.abs(v) / v_stick, 0.0, 1.0)
    both = ctx.like_data(np.column_stack([share * np.sign(v), 1.0 - share]))
    return both[:, 0], np.clip(both[:, 1], 0.0, 1.0)


def dry_torque(r_j, coulomb, viscous, slide, hold, dq):
    """Torque of a dry friction on one joint: `coulomb` against the sliding motion plus
    viscous drag, and while stuck whatever part of the rest of the residual `r_j` it can hold
    (a stuck joint's friction balances its load, up to its Coulomb level)."""
    moving = coulomb * slide + viscous * dq
    held = coulomb * hold
    return moving + np.clip(r_j - moving, -held, held)


def holds(ctx) -> bool:
    """Whether the model has dry friction of its own on some fitted joint."""
    own = ctx.own
    return own is not None and own.held is not None and bool(np.any(own.coulomb > 0))


def rest(ctx, r0: np.ndarray, fits) -> np.ndarray:
    """The nominal residual `r0` less the predictions of `fits`, with the model's own dry
    friction applied after them rather than before. r0 is what that friction leaves of the
    torque: on a stuck joint, only the part beyond its Coulomb level. An effect found later
    (a payload's gravity torque) changes the torque the friction holds, so subtracting its
    prediction from r0 is wrong where the joint sticks: the friction would have held it (the
    xArm6's 1 N·m friction holds a light wrist joint 80% of an excitation, and the payload's
    prediction left a structured residual there that hid its friction). So the predictions
    are taken from the residual before the friction, and the friction is applied to what is
    left. Fits computed through that friction already (`Fit.through_own`) are subtracted
    after it, as they are."""
    fits = list(fits)
    total = sum((f.pred for f in fits), np.zeros_like(r0))
    if not holds(ctx):
        return r0 - total
    through = sum((f.pred for f in fits if f.through_own), np.zeros_like(r0))
    raw = r0 + ctx.own.held - (total - through)
    return beyond_dry_friction(ctx, raw, ctx.own.coulomb) - through


def beyond_dry_friction(ctx, r: np.ndarray, coulomb: np.ndarray) -> np.ndarray:
    """The residual `r` (N, n_fitted) less what a dry friction of level `coulomb` (per fitted
    joint, N·m) takes of it: its level against a sliding joint, and on a stuck joint whatever
    of r it can hold."""
    out = r.copy()
    for j in np.flatnonzero(coulomb > 0):
        slide, hold = stick_slip(ctx, j)
        out[:, j] -= dry_torque(r[:, j], coulomb[j], 0.0, slide, hold, 0.0)
    return out


def _friction(ctx, j, name):
    """Two forms, the better one kept: a smooth law (Coulomb level per direction through
    tanh(dq/v0), v0 fitted, as identified on a Panda) and a dry friction that sticks (as an
    engine simulates a joint's friction, and as a harmonic drive at rest behaves)."""
    v_fine = ctx.fine_signal("dq_light", j)
    dq = ctx.data.dq[:, j]
    lower = [0.0, 0.0, 0.0]
    scale = float(ctx.scale[j])

    def phi_for(v0):
        s = np.tanh(v_fine / v0)
        out = np.zeros((ctx.n, len(ctx.idx), 3))
        # both columns through one filter call (the filter treats columns independently)
        out[:, j, :2] = ctx.like_data(np.column_stack([np.maximum(s, 0.0), np.minimum(s, 0.0)]))
        out[:, j, 2] = dq
        return out

    def smooth(r, warm):
        def sse(v0):
            _, pred = linear_fit(phi_for(v0), r, ctx.weights, ctx.train, lower)
            return weighted_sse(r - pred, ctx.weights, ctx.train)
        # a warm start keeps its transition velocity: the levels it scales are refitted
        # linearly on every residual, so they cannot go stale
        v0 = warm if warm else bounded_search(sse, *V0_RANGE, grid=8)
        phi = phi_for(v0)
        theta, pred = linear_fit(phi, r, ctx.weights, ctx.train, lower)
        params = {"form": "smooth", "coulomb": float(0.5 * (theta[0] + theta[1])),
                  "coulomb_pos": float(theta[0]), "coulomb_neg": float(theta[1]),
                  "viscous": float(theta[2]), "transition_velocity": float(v0)}
        return Fit(params, pred, 4, columns={j: phi[:, j, :]}), \
            weighted_sse(r - pred, ctx.weights, ctx.train), v0

    def dry(r, warm):
        slide, hold = stick_slip(ctx, j)
        m = ctx.train
        sliding = m & (hold < 0.05)
        a = np.column_stack([slide[sliding], dq[sliding]])

        def predict(coulomb):
            rest = r[sliding, j] - coulomb * slide[sliding]
            viscous = max(float(np.linalg.lstsq(a[:, 1:], rest, rcond=None)[0][0]), 0.0) \
                if sliding.sum() > 10 else 0.0
            out = np.zeros_like(r)
            out[:, j] = dry_torque(r[:, j], coulomb, viscous, slide, hold, dq)
            return out, viscous

        def sse(coulomb):
            return weighted_sse(r - predict(coulomb)[0], ctx.weights, ctx.train)
        coulomb = bounded_search(sse, 1e-3 * scale, 2.0 * scale, grid=8, warm=warm,
                                 walk=True)
        pred, viscous = predict(coulomb)
        params = {"form": "dry", "coulomb": float(coulomb), "coulomb_pos": float(coulomb),
                  "coulomb_neg": float(coulomb), "viscous": viscous,
                  "transition_velocity": STICK_VELOCITY}
        # linear while it slides: a level against the motion and a viscous drag
        cols = np.column_stack([slide * (1.0 - hold), dq * (1.0 - hold)])
        return Fit(params, pred, 3, columns={j: cols}), sse(coulomb), coulomb

    def fitter(r, ctx, warm=None):
        # A warm start keeps the form it found (the form is chosen again only from scratch,
        # as before a candidate is judged). The dry form's level is its nonlinear parameter,
        # so from a warm start it is searched again from the neighbourhood of its last
        # optimum, walking as far as the residual has moved: held at its first value, a dry
        # friction first fitted on a residual that another effect dominated (a payload's
        # inertia on the iiwa's base joint took its level to 2.3 N·m) predicted worse than
        # nothing once that effect was found, ranked last and was never judged (a 1.1 N·m
        # friction missed beside six others). Letting the smooth form's transition velocity
        # walk as well drove light wrists to an asymmetric step (v0 at its 2 mm/s bound)
        # whose constant part took up a tilt's torque; it stays where it was found.
        forms = [f for f in (smooth, dry) if not warm or warm[0] == f.__name__]
        fit, _, x = min((f(r, warm[1] if warm else None) for f in forms), key=lambda x: x[1])
        fit.state = (fit.params["form"], x)
        return fit

    return Candidate("joint_friction", name, None, fitter)


def _armature(ctx, j, name):
    return linear_candidate("armature", name, None,
                            lambda: ctx.joint_column(j, ctx.data.ddq[:, j]),
                            lambda th: {"inertia": float(th[0])}, lower=[0.0])


# A drive saturates at the peaks of its command: a limit that clips the command on most of the
# log would leave the arm unable to follow it most of the time (a tracking loss no excitation
# experiment survives), and its "clipped excess" tau - clip(tau) is then nearly the whole torque
# less a constant, the signature of a friction or a gain error on a light joint. So the limit is
# searched only where it clips at most this share of the samples; a fit that wants a lower limit
# rests on that bound and is rejected. A quarter leaves room for the command's chatter at the
# limit: on the second plant, a drive clipping the peaks of a tracking arm clips 4-20% of the
# command, a friction posing as saturation on a light wrist 90-95%. A limit below what a joint
# needs to follow its path (the arm falls behind and the PD command winds up past the limit on
# 55-85% of the log) is outside this bound too: that is a tracking loss, not a peak saturation.
MAX_CLIPPED = 0.25
# the search itself reaches a little lower, so that a limit clipping just under MAX_CLIPPED (a
# drive at its peaks, chattering there) is fitted at its optimum instead of at the search's
# edge, where it could not be told from a fit that wants a lower limit still
SEARCH_CLIPPED = 0.3


def _saturation(ctx, j, name):
    # clip the raw log-rate torque, then filter like the residual: the drive clips the raw
    # command (which chatters once the joint saturates), and clipping does not commute with
    # the filter
    tau = ctx.fine_signal("tau_raw", j)
    mag = np.abs(tau)
    top = float(np.quantile(mag, 0.9995))
    lowest = max(float(np.quantile(mag, 1.0 - SEARCH_CLIPPED)), 1e-3)

    def predict(limit):
        pred = np.zeros((ctx.n, len(ctx.idx)))
        pred[:, j] = ctx.like_data(tau - np.clip(tau, -limit, limit))
        return pred

    def fitter(r, ctx, warm=None):
        def sse(limit):
            return weighted_sse(r - predict(limit), ctx.weights, ctx.train)
        if top <= lowest:
            return None
        limit = bounded_search(sse, lowest, top, grid=16, log_scale=False,
                               warm=warm[0] if warm else None)
        bound = None
        clipped = float(np.mean(mag >= limit))
        if clipped > MAX_CLIPPED:
            bound = (f"limit = {limit:.4g} N·m, where it would clip {clipped:.0%} of the "
                     f"samples (> {MAX_CLIPPED:.0%}): a drive saturates at its command's peaks "
                     "only")
        return Fit({"limit": limit}, predict(limit), 1, (limit,), bound=bound)

    return Candidate("torque_saturation", name, None, fitter)


def candidates(ctx):
    out = []
    for j, name in enumerate(ctx.names):
        out += [_friction(ctx, j, name), _armature(ctx, j, name), _saturation(ctx, j, name)]
    return out
