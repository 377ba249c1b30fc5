"""Effects that make the encoder read something other than the link position.

With the link at q_l and the encoder at q_m = q_l + theta·u(t), the torque that moved the link
is ID(q_m - theta·u), so the residual is r ≈ theta·Phi with
Phi = [ID(q_m - delta·u) - ID(q_m)] / delta, where u, du, ddu are filtered and differentiated
exactly like q (the filter is linear). To first order
Phi = -(dID/dq_j·u + dID/ddq_j·du + M[:, j]·ddu), so two inverse-dynamics passes per joint
and one mass-matrix pass serve every u.
  encoder_offset    u = 1                                     theta = offset [rad]
  joint_elasticity  u = lag_T(tau_j)                          theta = 1/k [rad/(N·m)]
  backlash          a family, by what carries the reading across the play:
    torque          u = S(play(∫tau_j dt)) (+ tau_j for a compliant contact): a motor-side
                    encoder ahead of the link by half the play in the direction of the
                    transmitted torque, until the torque's impulse reverses enough to carry
                    the motor across (motor-side dead band with free play, link-side play seen
                    through a motor encoder)
    motion          u = -S(play(q_j)): a reading behind the shaft by half the play in the
                    direction of motion, until the shaft travels back far enough (hysteresis
                    in the measurement)
    load            u = S(tanh(tau_j / band)) (+ tau_j): a play taken up over a band of the
                    transmitted torque rather than at once (a preloaded or worn gear whose
                    contact stiffens as it is loaded: the nonlinear stiffness of a harmonic
                    drive), no hysteresis
  play() switches between -1 and +1 once its input moves a threshold past its last turning
  point; S() places the switch in time (a shift) and gives it a duration (a Gaussian width).
  Threshold (the band, for "load"), shift and duration, the take-up dynamics, are fitted
  continuously (from a coarse grid); theta = width/2 [rad].
"""

from __future__ import annotations

import numpy as np
from scipy import signal
from scipy.ndimage import gaussian_filter1d

from .base import Candidate, Fit, bounded_search, linear_fit, solve_normal, weighted_sse
from .joint_torque import dry_torque, stick_slip, stick_slip_at

TAKE_UP_RANGE = (1e-3, 0.08)     # [s] lag of an elastic deflection; duration of a take-up
SHIFT_RANGE = (-0.06, 0.06)      # [s] when the play is crossed, relative to the driver
# a play crossed fewer times than this on the log is no play: its state is a slow ramp or a
# constant, i.e. an offset or a drift that the compliance column dresses up as backlash
MIN_CROSSINGS = 2
# the torque bands of a "load" take-up tried, as shares of the joint's RMS torque: a band much
# narrower is a play taken up at once (the "torque" form), one much wider a linear compliance
LOAD_BAND = (0.02, 2.0)
# scales of a first-order deflection tried once the model's own friction is applied
RESCALE_RANGE = (0.05, 3.0)


def _partials(ctx, j):
    """(dID/dq_j, dID/ddq_j, M[:, j]) at every sample, each (N, n_fitted); numerical in q and
    dq, exact (the mass matrix column) in ddq."""
    def compute():
        jj = ctx.idx[j]
        base = ctx.base_id()
        Q = ctx.Q.copy()
        Q[:, jj] += 1e-4
        dq_ = (ctx.inverse_dynamics(Q=Q) - base) / 1e-4
        DQ = ctx.DQ.copy()
        DQ[:, jj] += 1e-3
        ddq_ = (ctx.inverse_dynamics(DQ=DQ) - base) / 1e-3
        mass = ctx.mass_matrices()[:, ctx.idx, jj]
        if ctx.own is not None:  # the model's own damping and armature act on the link too
            ddq_[:, j] += ctx.own.damping[j]
            mass[:, j] += ctx.own.armature[j]
        return dq_, ddq_, mass
    return ctx.cached(("partials", j), compute)


def shift_regressor(ctx, j, u, du, ddu):
    """Regressor of the position correction q_l = q_m - theta·u on fitted joint j:
    ID(q_m - theta·u) - ID(q_m) ≈ theta·Phi (first order), (N, n_fitted)."""
    a, b, c = _partials(ctx, j)
    return -(a * u[:, None] + b * du[:, None] + c * ddu[:, None])


def lagged(u, lag, rate):
    """First-order lag with time constant `lag` [s], started at rest on u[0]."""
    if lag <= 0:
        return u
    a = np.exp(-1.0 / (lag * rate))
    return signal.lfilter([1 - a], [1, -a], u, zi=[a * u[0]])[0]


class ShiftFit:
    """Fast non-negative least squares of a residual on position-correction regressors of one
    joint. A regressor is a triplet (u, du, ddu) on the analysis grid; since
    Phi = -(a·u + b·du + c·ddu) with fixed sensitivities a, b, c, the normal equations reduce
    to per-sample 3 x 3 forms computed once per residual, and each trial triplet costs O(N)
    instead of O(N x joints)."""

    def __init__(self, ctx, j, r):
        a, b, c = _partials(ctx, j)
        m, w = ctx.train, ctx.weights
        sens = np.stack([a[m], b[m], c[m]], axis=2)                   # (N_train, n, 3)
        self.ctx, self.j, self.mask = ctx, j, m
        self.form = np.einsum("tjp,j,tjq->tpq", sens, w, sens)         # (N_train, 3, 3)
        self.proj = np.einsum("tjp,j,tj->tp", sens, w, r[m])           # (N_train, 3)
        self.energy = float((r[m] ** 2 * w).sum())

    def fit(self, triplets):
        """(theta >= 0, weighted train SSE) for regressors `triplets`."""
        us = [np.stack([x[self.mask] for x in tr], axis=1) for tr in triplets]
        p = len(us)
        gram = np.empty((p, p))
        for i in range(p):
            for k in range(i, p):
                gram[i, k] = gram[k, i] = np.einsum("tp,tpq,tq->", us[i], self.form, us[k])
        c = -np.array([np.einsum("tp,tp->", u, self.proj) for u in us])
        theta = solve_normal(gram, c, np.zeros(p), np.full(p, np.inf))
        return theta, self.energy - 2 * theta @ c + theta @ gram @ theta

    def predict(self, triplets, theta) -> np.ndarray:
        return sum(t * shift_regressor(self.ctx, self.j, *tr) for t, tr in zip(theta, triplets))

    def deflection(self, triplets, theta) -> tuple:
        """(joint, u, du, ddu) of the total deflection sum(theta_i · triplet_i)."""
        parts = [sum(t * tr[k] for t, tr in zip(theta, triplets)) for k in range(3)]
        return (self.j, *parts)


def _elasticity(ctx, j, name):
    tau = ctx.fine_signal("tau_light", j)
    rate = ctx.fine.rate
    friction = own_friction(ctx, j)
    held = None if friction is None else HeldElasticity(ctx, j, friction)

    def triplet(lag):
        return ctx.like_data(lagged(tau, lag, rate), derivatives=True)

    def linear(r, warm):
        model = ShiftFit(ctx, j, r)
        lag = warm[0] if warm else bounded_search(lambda x: model.fit([triplet(x)])[1],
                                                  *TAKE_UP_RANGE, grid=8)
        cols = [triplet(lag)]
        theta, _ = model.fit(cols)
        return float(theta[0]), lag, model.predict(cols, theta), model.deflection(cols, theta)

    def fitter(r, ctx, warm=None):
        if held is None:
            c, lag, pred, deflection = linear(r, warm)
        else:
            c, lag, pred, deflection = held.fit(r, triplet, warm)
        return Fit({"stiffness": 1.0 / c if c > 0 else float("inf"), "compliance": c,
                    "take_up_time": float(lag)}, pred, 2, (lag, c), deflection=deflection,
                   first_order=held is None, through_own=held is not None)

    return Candidate("joint_elasticity", name, None, fitter)


def own_friction(ctx, j):
    """`OwnFriction` of fitted joint j if the model has dry friction there, else None."""
    own = ctx.own
    if own is None or own.held is None or not own.coulomb[j] > 0:
        return None
    return OwnFriction(ctx, j)


class OwnFriction:
    """The model's own dry friction on fitted joint j, seen by a reading-side effect. The
    friction acts at the link's motion, and the reading leads or lags the link by the
    deflection: where the link sticks (at every reversal, and longer on a joint held by 1 N·m
    as the xArm6's are) the reading may keep moving, through an elastic transmission's wind-up
    or a play's take-up. The model's friction evaluated at the reading then slides where the
    link holds, which is most of the residual such a joint leaves (about 5x the rigid-body
    part of an elasticity on the xArm6's base joint); the first-order rigid-body regressor
    alone explains a few percent of it. `given(r)` adds the change of that friction from the
    reading's motion to the link's, stick and slip included, to a first-order prediction."""

    def __init__(self, ctx, j):
        self.ctx, self.j = ctx, j
        self.coulomb = float(ctx.own.coulomb[j])
        self.held = ctx.own.held[:, j]
        self.v = ctx.fine_signal("dq_light", j)

    def given(self, r):
        """predict(first_order, rate) on residual r: `first_order` (N, n_fitted), a prediction
        without the friction's change, plus that change on joint j for a deflection whose rate
        at the log rate is `rate` (zero change for a zero rate, whatever the other findings
        took out of r). The friction at the reading is computed once per residual."""
        j, ctx = self.j, self.ctx
        raw = r[:, j] + self.held   # the residual before the model's friction took its part
        at_reading = dry_torque(raw, self.coulomb, 0.0, *stick_slip(ctx, j), 0.0)

        def predict(first_order, rate):
            pred = first_order.copy()
            slide, hold = stick_slip_at(ctx, self.v - rate)
            pred[:, j] += dry_torque(raw - pred[:, j], self.coulomb, 0.0, slide, hold,
                                     0.0) - at_reading
            return pred
        return predict

    def rescale(self, r, first_order, rate, lo=RESCALE_RANGE[0], hi=RESCALE_RANGE[1]):
        """The scale a in [lo, hi] (or 0) of a first-order fit's deflection that fits r best
        once the friction's change is included: (a, prediction)."""
        w, m = self.ctx.weights, self.ctx.train
        predict = self.given(r)

        def sse(a):
            return weighted_sse(r - predict(a * first_order, a * rate), w, m)
        a = bounded_search(sse, lo, hi, grid=8)
        a = a if sse(a) < weighted_sse(r, w, m) else 0.0
        return a, predict(a * first_order, a * rate)


class HeldElasticity:
    """An elastic joint whose model has dry friction of its own (`OwnFriction`): the
    compliance and its lag are searched with the friction's change included; the rigid-body
    part stays first order."""

    def __init__(self, ctx, j, friction: OwnFriction):
        self.ctx, self.j, self.friction = ctx, j, friction
        self.tau = ctx.fine_signal("tau_light", j)
        # deflection at the log's peak torque from 1e-4 to 0.05 rad
        peak = float(np.abs(self.tau).max()) or 1.0
        self.range = (1e-4 / peak, 0.05 / peak)
        self.rates: dict = {}

    def _rates(self, lag):
        """The deflection's rate per unit compliance at the log rate (the last few kept: a
        long log's are large)."""
        if lag not in self.rates:
            if len(self.rates) > 8:
                self.rates.clear()
            rate = self.ctx.fine.rate
            self.rates[lag] = np.gradient(lagged(self.tau, lag, rate)) * rate
        return self.rates[lag]

    def fit(self, r, triplet, warm):
        ctx, j = self.ctx, self.j
        w, m = ctx.weights, ctx.train
        rigid = {}
        with_friction = self.friction.given(r)

        def regressor(lag):
            if lag not in rigid:
                rigid[lag] = shift_regressor(ctx, j, *triplet(lag))
            return rigid[lag]

        def predict(c, lag):
            return with_friction(c * regressor(lag), c * self._rates(lag))

        def sse(c, lag):
            return weighted_sse(r - predict(c, lag), w, m)

        def best_c(lag, start=None):
            return bounded_search(lambda c: sse(c, lag), *self.range, grid=6, warm=start)

        if warm:
            lag, c = warm
            c = best_c(lag, c if c > 0 else None)
        else:
            lags = np.geomspace(*TAKE_UP_RANGE, 5)
            lag, c = min(((x, best_c(x)) for x in lags), key=lambda y: sse(y[1], y[0]))
        lag = bounded_search(lambda x: sse(c, x), *TAKE_UP_RANGE, warm=lag)
        c = best_c(lag, c)
        if sse(c, lag) >= weighted_sse(r, w, m):   # the search's range starts above zero
            c = 0.0
        u, du, ddu = (c * x for x in triplet(lag))
        return c, lag, predict(c, lag), (j, u, du, ddu)


def play(x: np.ndarray, width: float) -> np.ndarray:
    """The backlash (play) operator's state in [-1, 1]: +1 once x has risen `width` above
    the point where it last turned, -1 once it has fallen that far below it."""
    out = np.empty(len(x))
    y = float(x[0])
    for k, v in enumerate(x.tolist()):
        if v - y > width:
            y = v - width
        elif y - v > width:
            y = v + width
        out[k] = (v - y) / width
    return out


BACKLASH_DRIVERS = {"torque": "tau", "motion": "dq", "load": "tau"}   # what moves each form


def play_side(form: str, driver: np.ndarray, threshold: float, rate: float) -> np.ndarray:
    """Which side of its play a reading is on, in [-1, 1], for a backlash of `form` driven by
    `driver` (the signal BACKLASH_DRIVERS names, sampled at `rate`): the play operator on the
    torque's impulse ("torque") or on the shaft's travel, against it ("motion"), or a take-up
    over a torque band of width `threshold` ("load")."""
    if form == "load":
        return np.tanh(driver / threshold)
    sign = 1.0 if form == "torque" else -1.0
    return sign * play(np.cumsum(driver) / rate, threshold)


def side_crossings(form: str, side: np.ndarray) -> int:
    """How many times a reading goes from one side of its play to the other: a full swing of
    the play state, or for "load" of the torque from one edge of its band to the other."""
    return play_crossings(side, np.tanh(1.0) if form == "load" else 0.999)


def shift_smooth(x, shift, width, rate):
    """x advanced by `shift` [s] (a negative shift delays it) and smoothed by a Gaussian of
    standard deviation `width` [s]. Both are linear and time-invariant, so they commute with the
    analysis filter: the fit applies them on the analysis grid, a profile on the log rate."""
    if shift:
        k = np.arange(len(x), dtype=float)
        x = np.interp(k + shift * rate, k, x)
    return gaussian_filter1d(x, width * rate, mode="nearest") if width > 0 else x


def _backlash(ctx, j, name):
    """Which side of the play the encoder is on follows a play operator on the integral of the
    driver: the torque (its impulse must reverse to carry the motor across: motor-side dead
    band, link-side play behind a motor encoder) or the velocity (the shaft must travel back
    to drag the reading along: hysteresis in the measurement). The switch is then placed in
    time (shift) and given a duration (width), both fitted, as is the play threshold."""
    col = ctx.fine_cols[j]
    rate = ctx.data.rate
    take = ctx.data.take
    step = take.step or 1
    fine = {"tau": ctx.fine.tau[take, col], "dq": ctx.fine.dq[take, col]}
    drivers = {form: fine[signal] for form, signal in BACKLASH_DRIVERS.items()}
    compliance = ctx.like_data(ctx.fine_signal("tau_light", j), derivatives=True)
    friction = own_friction(ctx, j)
    states = {}

    def state(form, threshold):
        """u0 filtered and differentiated like q, on the analysis grid, for one threshold."""
        key = (form, round(float(np.log(threshold)), 4))
        if key not in states:
            if len(states) > 64:
                states.clear()
            u0 = play_side(form, drivers[form], threshold, rate)
            fine = np.interp(np.arange(len(ctx.fine.t)), np.arange(take.start,
                             take.start + step * len(u0), step)[:len(u0)], u0)
            states[key] = ctx.like_data(fine, derivatives=True)
        return states[key]

    smoothed = {}

    def triplets(form, threshold, shift, width):
        # smooth once per (threshold, width): the grid then only shifts
        key = (form, round(float(np.log(threshold)), 4), round(float(np.log(width)), 4))
        if key not in smoothed:
            if len(smoothed) > 32:
                smoothed.clear()
            smoothed[key] = [shift_smooth(x, 0.0, width, rate) for x in state(form, threshold)]
        cols = [tuple(shift_smooth(x, shift, 0.0, rate) for x in smoothed[key])]
        return cols + [compliance] if form != "motion" else cols

    def fitter(r, ctx, warm=None):
        model = ShiftFit(ctx, j, r)
        through = None if friction is None else friction.given(r)

        def sized(form, x):
            """(weighted train SSE, theta) of the play with take-up x; through the model's own
            friction where it has one, whose stick and slip follow the link, not the
            reading. x may carry a fourth entry, the scale of the first-order theta (else
            it is searched)."""
            cols = triplets(form, *x[:3])
            theta, sse = model.fit(cols)
            if friction is None:
                return sse, theta
            first_order, rate_ = model.predict(cols, theta), fine_rate(form, x[:3], theta)
            if len(x) > 3:
                scale, pred = x[3], through(x[3] * first_order, x[3] * rate_)
            else:
                scale, pred = friction.rescale(r, first_order, rate_)
            return weighted_sse(r - pred, ctx.weights, ctx.train), scale * np.asarray(theta)

        def polished(form, ranges, x):
            """x refined with every parameter at once; where the model has dry friction, on
            the fit through it, its scale searched with the take-up. (Searched without the
            friction and sized through it afterwards, a take-up 10 ms behind a torque band on
            the xArm6's base joint stopped at a lead and a duration that left 1.7x the
            optimum's RMS on the joint.)"""
            if friction is None:
                return _polish_play(lambda y: sized(form, y)[0], ranges, x)
            first_order = model.fit(triplets(form, *x))[0]
            scaled = sized(form, x)[1]
            scale = float(scaled[0] / first_order[0]) if first_order[0] > 0 else 1.0
            lo, hi = RESCALE_RANGE
            y = _polish_play(lambda y: sized(form, y)[0], ranges + [RESCALE_RANGE],
                             list(x) + [float(np.clip(scale, lo, hi))])
            return y[:3]

        best = None
        for form, d in drivers.items():
            if warm and warm[0] != form:
                continue
            scale = float(np.sqrt(np.mean(d ** 2))) or 1.0  # x 1 s: units of the integral
            # a band is a share of the torque itself; an impulse or a travel, of its integral
            band = LOAD_BAND if form == "load" else (1e-4, 0.05)
            ranges = [(band[0] * scale, band[1] * scale), SHIFT_RANGE, TAKE_UP_RANGE]
            x = _search_play(lambda y: model.fit(triplets(form, *y))[1], ranges,
                             warm[1] if warm else None)
            sse, theta = sized(form, x)
            if best is None or sse < best[0]:
                best = (sse, form, x, theta, ranges)
        _, form, x, theta, ranges = best
        if not warm:   # the best form's take-up refined (the polish costs more than the grid)
            x = polished(form, ranges, x)
            theta = sized(form, x)[1]
        crossings = side_crossings(form, play_side(form, drivers[form], x[0], rate))
        bound = None
        if crossings < MIN_CROSSINGS:
            bound = (f"its play is crossed {crossings} time(s) on this log: an offset or a "
                     "drift, not backlash")
        elif abs(x[1]) >= 0.99 * SHIFT_RANGE[1]:
            bound = (f"its switch is placed {x[1] * 1e3:+.0f} ms from its driver, the edge of "
                     "the search: no play is crossed that long before or after its cause")
        elif form == "motion" and friction is not None and x[2] < 2 * TAKE_UP_RANGE[0]:
            bound = (f"its take-up lasts {x[2] * 1e3:.1f} ms, about the shortest searched: a "
                     "reading that jumps by the play at once at every reversal of the motion "
                     "is, on a joint whose model has dry friction, a change of that friction's "
                     "level, not a play")
        cols = triplets(form, *x)
        pred = model.predict(cols, theta)
        if friction is not None:   # theta is sized with the model's friction at the link
            pred = through(pred, fine_rate(form, x, theta))
        params = {"width": float(2 * theta[0]), "form": form, "threshold": float(x[0]),
                  "lead": float(x[1]), "take_up_time": float(x[2])}
        if form != "motion":
            params["compliance"] = float(theta[1])
        return Fit(params, pred, 5 if form != "motion" else 4, (form, tuple(x)), bound=bound,
                   deflection=model.deflection(cols, theta), first_order=friction is None,
                   through_own=friction is not None)

    def fine_rate(form, x, theta):
        """The fitted deflection's rate at the log rate (the grid's play state, interpolated,
        then shifted and smoothed there: both commute with the analysis filter)."""
        threshold, shift, width = x
        u0 = play_side(form, drivers[form], threshold, rate)
        grid = np.arange(take.start, take.start + step * len(u0), step)[:len(u0)]
        u = theta[0] * shift_smooth(np.interp(np.arange(len(ctx.fine.t)), grid, u0), shift,
                                    width, ctx.fine.rate)
        if form != "motion":
            u = u + theta[1] * ctx.fine_signal("tau_light", j)
        return np.gradient(u) * ctx.fine.rate

    return Candidate("backlash", name, None, fitter, nests="joint_elasticity")


def play_crossings(u: np.ndarray, edge: float = 0.999) -> int:
    """How many times a play state goes from one side of the play (beyond +edge) to the other
    (beyond -edge)."""
    sides = np.sign(u[np.abs(u) >= edge])
    return int(np.count_nonzero(np.diff(sides))) if sides.size else 0


def _search_play(objective, ranges, warm):
    """Threshold (log-spaced), shift (linear) and width (log-spaced) on a grid, then refined
    one at a time by continuous searches; a warm start refines only."""
    import itertools
    if warm:
        x = list(warm)
    else:
        grid = itertools.product(np.geomspace(*ranges[0], 4), np.geomspace(*ranges[2], 4),
                                 np.linspace(*ranges[1], 9))   # shift innermost: see triplets
        x = list(min(((a, c, b) for a, b, c in grid), key=lambda y: objective(list(y))))
    for _ in range(1 if warm else 2):
        for i, (lo, hi) in enumerate(ranges):
            def f(v, i=i):
                y = list(x)
                y[i] = v
                return objective(y)
            x[i] = bounded_search(f, lo, hi, warm=x[i], log_scale=(i != 1))
    return x


def _polish_play(objective, ranges, x, evaluations: int = 60):
    """x refined by a simplex search over all its parameters at once. A take-up's shift and
    its duration trade against each other (a delay plus a smoothing mimics a lag), so searches
    one parameter at a time stall in that valley. Threshold, shift and width, then any further
    parameter (log-scaled, as the first and third)."""
    from scipy.optimize import minimize
    logs = [True, False, True] + [True] * (len(x) - 3)

    def to_unit(y):
        return [(np.log(v) - np.log(lo)) / (np.log(hi) - np.log(lo)) if lg else (v - lo) / (hi - lo)
                for v, (lo, hi), lg in zip(y, ranges, logs)]

    def from_unit(u):
        u = np.clip(u, 0.0, 1.0)
        return [float(np.exp(np.log(lo) + c * (np.log(hi) - np.log(lo)))) if lg
                else float(lo + c * (hi - lo)) for c, (lo, hi), lg in zip(u, ranges, logs)]

    # a warm start may lie outside the ranges searched now (they are redrawn from the log);
    # from_unit clips it anyway, and a simplex built around the clipped point is not flattened
    # against the bound the way scipy's own clipping of an outside simplex flattens it
    start = np.clip(to_unit(x), 0.0, 1.0)
    dim = len(x)
    res = minimize(lambda u: objective(from_unit(u)), start, method="Nelder-Mead",
                   bounds=[(0.0, 1.0)] * dim,
                   options={"maxfev": evaluations, "xatol": 1e-3, "fatol": 0.0,
                            "initial_simplex": np.vstack([start] + [
                                start + 0.05 * np.eye(dim)[k] if start[k] < 0.95
                                else start - 0.05 * np.eye(dim)[k] for k in range(dim)])})
    return from_unit(res.x) if res.fun < objective(list(x)) else list(x)


def _offset(ctx, j, name):
    ones, zeros = np.ones(ctx.n), np.zeros(ctx.n)

    def fitter(r, ctx, warm=None):
        if ctx.partial:
            return net_of_partial(r, ctx)
        model = ShiftFit(ctx, j, r)
        # ShiftFit keeps theta >= 0; an offset has either sign, so fit both and keep the better
        best = None
        for sign in (1.0, -1.0):
            trial = [(sign * ones, zeros, zeros)]
            theta, sse = model.fit(trial)
            if best is None or sse < best[0]:
                best = (sse, sign * float(theta[0]))
        return make(best[1])

    def make(offset, net=None):
        offset = float(np.clip(offset, -np.pi, np.pi))
        bound = "offset = ±π" if abs(offset) >= np.pi else None
        own = offset * shift_regressor(ctx, j, ones, zeros, zeros)
        return Fit({"offset": offset}, own if net is None else offset * net, 1, bound=bound,
                   deflection=(j, offset * ones, zeros, zeros),
                   own=None if net is None else own)

    def net_of_partial(r, ctx):
        """The offset fitted with the findings in `ctx.partial` refitted beside it."""
        phi = ctx.partial_out(shift_regressor(ctx, j, ones, zeros, zeros)[:, :, None])
        theta, _ = linear_fit(phi, r, ctx.weights, ctx.train)
        return make(float(theta[0]), phi[:, :, 0])

    return Candidate("encoder_offset", name, None, fitter)


def exact_prediction(ctx, deflection) -> np.ndarray:
    """ID at the link angles the deflection implies minus ID at the readings: the prediction
    of a reading-side effect without the first-order expansion (which leaves about
    offset² x d²g/dq² of gravity torque, 0.01 N·m at 0.02 rad: the size of the noise floor)."""
    j, u, du, ddu = deflection
    jj = ctx.idx[j]
    Q, DQ, DDQ = ctx.Q.copy(), ctx.DQ.copy(), ctx.DDQ.copy()
    Q[:, jj] -= u
    DQ[:, jj] -= du
    DDQ[:, jj] -= ddu
    out = ctx.inverse_dynamics(Q, DQ, DDQ) - ctx.base_id()
    if ctx.own is not None:
        out[:, j] -= ctx.own.damping[j] * du + ctx.own.armature[j] * ddu
    return out


def candidates(ctx):
    out = []
    for j, name in enumerate(ctx.names):
        out.append(_offset(ctx, j, name))
        out.append(_elasticity(ctx, j, name))
        out.append(_backlash(ctx, j, name))
    return out
