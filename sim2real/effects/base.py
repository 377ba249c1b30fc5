"""Hypotheses and their fits: every effect turns into regressors on the torque residual."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class OwnTerms:
    """The model's own joint terms on the fitted joints, (n_fitted,) each: viscous damping,
    armature and dry-friction level, and `held` (N, n_fitted), the torque the model's dry
    friction takes on the nominal residual. A reading-side effect (the reading is not the link
    angle) moves these too: they act at the link's motion, not at the reading's."""

    damping: np.ndarray
    armature: np.ndarray
    coulomb: np.ndarray
    held: np.ndarray | None   # None until the nominal residual is aligned


@dataclass
class Context:
    """What the candidates need: the engine (nominal model), conditioned signals at the log
    rate (`fine`) and on the analysis grid (`data`), full joint arrays Q, DQ, DDQ (model joint
    order), the train mask and the per-joint residual weights. `idx` are the model indices of
    the fitted joints (`names`); `moving_idx` those of every logged joint."""

    engine: object
    idx: list
    names: list
    data: object
    fine: object
    Q: np.ndarray
    DQ: np.ndarray
    DDQ: np.ndarray
    train: np.ndarray
    weights: np.ndarray
    scale: np.ndarray            # per fitted joint: RMS torque [N·m]
    links: list                  # (link, parent joint) of the moving links
    last_link: str
    fine_cols: list              # column of each fitted joint in the log-rate arrays
    cache: dict = field(default_factory=dict)
    # per fitted joint, (N, p) regressors of the findings so far that are refitted beside a
    # new candidate while it is ranked (`partial_out`); None outside the ranking
    partial: dict | None = None
    own: OwnTerms | None = None  # set by `diagnose.prepare` once the nominal residual is known
    # per fitted joint, the smallest noise floor [N·m]: what the log's torque channel resolves
    # (`significance.TORQUE_RESOLUTION`); None: no bound
    resolution: np.ndarray | None = None

    @property
    def n(self) -> int:
        return self.Q.shape[0]

    def cached(self, key, compute: Callable):
        """compute() once per key; shared by the candidates that need the same quantity."""
        if key not in self.cache:
            self.cache[key] = compute()
        return self.cache[key]

    def inverse_dynamics(self, Q=None, DQ=None, DDQ=None) -> np.ndarray:
        """Rigid-body torques at every sample, (N, n_fitted)."""
        Q = self.Q if Q is None else Q
        DQ = self.DQ if DQ is None else DQ
        DDQ = self.DDQ if DDQ is None else DDQ
        e = self.engine
        return np.array([e.inverse_dynamics(Q[k], DQ[k], DDQ[k])[self.idx]
                         for k in range(Q.shape[0])])

    def base_id(self) -> np.ndarray:
        return self.cached("id", self.inverse_dynamics)

    def mass_matrices(self) -> np.ndarray:
        return self.cached("mass", lambda: np.array([self.engine.mass_matrix(q) for q in self.Q]))

    def joint_column(self, j: int, values: np.ndarray) -> np.ndarray:
        """(N, n_fitted, 1) regressor that is `values` on fitted joint j and zero elsewhere."""
        phi = np.zeros((self.n, len(self.idx), 1))
        phi[:, j, 0] = values
        return phi

    def partial_out(self, phi: np.ndarray) -> np.ndarray:
        """`phi` (N, n_fitted, p) with each joint's columns made orthogonal, on the train
        samples, to that joint's regressors in `partial` (Frisch-Waugh-Lovell): a fit on the
        result gains what the candidate gains once those findings are refitted beside it. A
        friction fitted first holds a constant torque per joint in its Coulomb asymmetry, so
        a gravity-shaped effect found after it (a tilt, a link mass, an encoder offset) looks
        small on the residual it leaves, though the two fitted together explain the log."""
        if not self.partial:
            return phi
        out = phi.copy()
        m = self.train
        for j, cols in self.partial.items():
            if not np.any(phi[:, j]):
                continue
            coef = np.linalg.lstsq(cols[m], phi[m, j, :], rcond=None)[0]
            out[:, j, :] -= cols @ coef
        return out

    def fine_signal(self, name: str, j: int) -> np.ndarray:
        """Log-rate signal `name` (tau_raw, tau_light, dq_light) of fitted joint j."""
        return getattr(self.fine, name)[:, self.fine_cols[j]]

    def like_data(self, x_fine: np.ndarray, derivatives: bool = False):
        """A log-rate signal filtered like the data, on the analysis grid."""
        return self.fine.like_data(x_fine, self.data, derivatives)


@dataclass
class Fit:
    """A fitted hypothesis: physical params, its predicted residual (N, n_fitted), how many
    parameters it used, and `state`: the nonlinear parameters, to warm-start a later refit."""

    params: dict
    pred: np.ndarray
    k: int
    state: tuple = ()
    bound: str | None = None     # set when the fit rests on a physical bound it cannot cross
    # for an effect on the reading: (fitted joint, u, du, ddu), the reading minus the link
    # angle on the analysis grid, so that the first-order prediction can be made exact
    deflection: tuple | None = None
    # per fitted joint, the regressors (N, p) the prediction is linear in at `state` (a
    # friction's), for `Context.partial`
    columns: dict | None = None
    # when `pred` is net of the findings refitted beside it (`Context.partial`): the effect's
    # own prediction
    own: np.ndarray | None = None
    # False when the prediction is not the first-order expansion that `search._polish` makes
    # exact (an elasticity seen through the model's own dry friction)
    first_order: bool = True
    # True when `pred` already includes the change of the model's own dry friction (a delay
    # or a reading-side effect computed through it): `joint_torque.rest` adds it as it is
    through_own: bool = False

    def alone(self) -> Fit:
        """This fit with its own prediction, not the one net of the refitted findings."""
        if self.own is None:
            return self
        return Fit(self.params, self.own, self.k, self.state, self.bound, self.deflection,
                   self.columns, first_order=self.first_order, through_own=self.through_own)

    def rescaled(self, alpha: float, pred: np.ndarray) -> Fit:
        """This fit with its deflection scaled by `alpha` and prediction `pred`."""
        params = dict(self.params)
        for key in ("offset", "width", "compliance"):
            if key in params:
                params[key] = params[key] * alpha
        if "stiffness" in params and alpha > 0:
            params["stiffness"] = params["stiffness"] / alpha
        j, *uvw = self.deflection
        return Fit(params, pred, self.k, self.state, self.bound,
                   (j, *(alpha * x for x in uvw)))


def weighted_sse(r: np.ndarray, w: np.ndarray, mask: np.ndarray) -> float:
    return float(((r[mask] ** 2) * w).sum())


def _box_qp(gram, c, lo, hi):
    """argmin θ'Gθ - 2c'θ over lo <= θ <= hi for a few parameters: the optimum of a convex QP
    on a box is the unconstrained optimum on one of its faces, so every face (each parameter
    free, at its lower or at its upper bound) is solved and the best feasible one kept."""
    import itertools
    p = len(c)
    choices = [[None] + [b for b in (lo[i], hi[i]) if np.isfinite(b)] for i in range(p)]
    best, best_val = None, np.inf
    ridge = 1e-12 * max(float(np.trace(gram)), 1e-300)
    if p <= 2:
        small = _box_qp_scalar(gram.tolist(), c.tolist(), lo.tolist(), hi.tolist(), ridge,
                               choices)
        if small is not None:
            return np.array(small)
    for combo in itertools.product(*choices):
        theta = np.array([0.0 if v is None else v for v in combo])
        free = [i for i, v in enumerate(combo) if v is None]
        if free:
            fixed = [i for i in range(p) if i not in free]
            rhs = c[free] - gram[np.ix_(free, fixed)] @ theta[fixed]
            sub = gram[np.ix_(free, free)] + ridge * np.eye(len(free))
            theta[free] = np.linalg.solve(sub, rhs)
            if np.any(theta[free] < lo[free] - 1e-12) or np.any(theta[free] > hi[free] + 1e-12):
                continue
        val = theta @ gram @ theta - 2 * c @ theta
        if val < best_val:
            best, best_val = theta, val
    return best


def _box_qp_scalar(g, c, lo, hi, ridge, choices):
    """`_box_qp` for one or two parameters in Python floats: the same faces in the same order,
    solved in closed form (the fits of the play and offset searches call it thousands of times,
    where numpy's per-call overhead is most of the cost). None when a face is singular (then
    the general path decides)."""
    import itertools
    p = len(c)
    best, best_val = None, float("inf")
    for combo in itertools.product(*choices):
        theta = [0.0 if v is None else float(v) for v in combo]
        free = [i for i, v in enumerate(combo) if v is None]
        if len(free) == 1:
            i, k = free[0], 1 - free[0]
            rhs = c[i] - (g[i][k] * theta[k] if p == 2 else 0.0)
            theta[i] = rhs / (g[i][i] + ridge)
        elif len(free) == 2:
            a, b, e, d = g[0][0] + ridge, g[0][1], g[1][0], g[1][1] + ridge
            det = a * d - b * e
            if det == 0:
                return None
            theta = [(c[0] * d - b * c[1]) / det, (a * c[1] - e * c[0]) / det]
        if any(theta[i] < lo[i] - 1e-12 or theta[i] > hi[i] + 1e-12 for i in free):
            continue
        val = sum(theta[i] * g[i][k] * theta[k] for i in range(p) for k in range(p)) \
            - 2 * sum(c[i] * theta[i] for i in range(p))
        if val < best_val:
            best, best_val = theta, val
    return best


def solve_normal(gram, c, lo, hi) -> np.ndarray:
    """Bounded least squares from its normal equations (gram θ = c), columns rescaled."""
    scale = np.sqrt(np.maximum(np.diag(gram), 1e-300))
    return _box_qp(gram / np.outer(scale, scale), c / scale, lo * scale, hi * scale) / scale


def linear_fit(phi: np.ndarray, r: np.ndarray, w: np.ndarray, mask: np.ndarray,
               lower=None, upper=None):
    """Weighted least squares r ≈ phi·theta over `mask`, with optional bounds; (theta, pred)."""
    p = phi.shape[2]
    lo = -np.inf * np.ones(p) if lower is None else np.asarray(lower, float)
    hi = np.inf * np.ones(p) if upper is None else np.asarray(upper, float)
    pm, rm = phi[mask], r[mask]
    if p <= 4:
        # the weighted normal equations as matrix products (BLAS), not a 3-operand einsum
        flat = pm.reshape(-1, p)
        weighted = (pm * w[None, :, None]).reshape(-1, p)
        theta = solve_normal(weighted.T @ flat, weighted.T @ rm.reshape(-1), lo, hi)
    else:
        sw = np.sqrt(w)[None, :, None]
        a = (pm * sw).reshape(-1, p)
        b = (rm * sw[..., 0]).reshape(-1)
        norm = np.linalg.norm(a, axis=0)
        norm[norm == 0] = 1.0
        res = lsq_linear(a / norm, b, bounds=(lo * norm, hi * norm), method="trf")
        theta = res.x / norm
    return theta, (phi.reshape(-1, p) @ theta).reshape(phi.shape[:2])


@dataclass
class Candidate:
    """One hypothesis: an effect at a joint or link. `fitter(r, ctx, warm)` returns a Fit or
    None; `warm` is the state of an earlier fit (then only a cheap refit is needed) or None."""

    effect: str
    joint: str | None
    link: str | None
    fitter: Callable
    nests: str | None = None     # a simpler effect this one contains (backlash: elasticity)

    def fit(self, r, ctx, warm=None) -> Fit | None:
        return self.fitter(r, ctx, warm)

    @property
    def label(self) -> str:
        where = self.link or self.joint
        return f"{self.effect}@{where}" if where else self.effect


def at_bound(theta, lower, upper, what: str) -> str | None:
    """Which nonzero finite bound `theta` rests on, if any (a zero bound only says the effect
    is absent; a nonzero one that the data push against says no physical value fits)."""
    for bounds in (lower, upper):
        if bounds is None:
            continue
        for x, b in zip(theta, bounds):
            if np.isfinite(b) and b != 0 and abs(x - b) <= 1e-6 * max(1.0, abs(b)):
                return f"{what} = {b:.4g}"
    return None


def linear_candidate(effect, joint, link, phi_fn, to_params, lower=None, upper=None):
    """A hypothesis whose residual is linear in its parameters; phi is built lazily."""
    holder = {}

    def fitter(r, ctx, warm=None):
        if "phi" not in holder:
            holder["phi"] = phi_fn()
        phi = holder["phi"]
        if not np.any(phi):
            return None
        theta, pred = linear_fit(ctx.partial_out(phi), r, ctx.weights, ctx.train, lower, upper)
        own = (phi.reshape(-1, phi.shape[2]) @ theta).reshape(phi.shape[:2]) \
            if ctx.partial else None
        return Fit(to_params(theta), pred, phi.shape[2],
                   bound=at_bound(theta, lower, upper, f"{effect} parameter"), own=own)

    return Candidate(effect, joint, link, fitter)


def bounded_search(objective, lo: float, hi: float, grid: int = 12, log_scale: bool = True,
                   warm: float | None = None, walk: bool = False) -> float:
    """Minimise a 1-D objective on [lo, hi]: a coarse grid (or the warm start's neighbourhood)
    brackets the minimum, then Brent's method refines it to a continuous value. With `walk`,
    the warm start's neighbourhood walks downhill, a step at a time, while its lowest point is
    at its edge: for a parameter whose objective may have moved far since the warm start was
    found (a residual that another effect dominated when it was)."""
    from scipy.optimize import minimize_scalar
    f = (lambda u: objective(float(np.exp(u)))) if log_scale else (lambda u: objective(float(u)))
    a, b = (np.log(lo), np.log(hi)) if log_scale else (lo, hi)
    if warm is not None:
        c = float(np.clip(np.log(warm) if log_scale else warm, a, b))
        width = 0.15 * (b - a)
        xs = sorted({float(x) for x in np.clip([c - width, c, c + width], a, b)})
        vals = [f(x) for x in xs]
        while walk:
            k = int(np.argmin(vals))
            if len(xs) < 2:
                break
            if k == 0 and xs[0] > a and vals[0] < vals[1]:
                xs.insert(0, max(xs[0] - width, a))
                vals.insert(0, f(xs[0]))
            elif k == len(xs) - 1 and xs[-1] < b and vals[-1] < vals[-2]:
                xs.append(min(xs[-1] + width, b))
                vals.append(f(xs[-1]))
            else:
                break
        xs = np.asarray(xs)
    else:
        xs = np.linspace(a, b, grid)
        vals = [f(x) for x in xs]
    k = int(np.argmin(vals))
    left, right = xs[max(k - 1, 0)], xs[min(k + 1, len(xs) - 1)]
    if right - left <= 0:
        return float(np.exp(xs[k]) if log_scale else xs[k])
    res = minimize_scalar(f, bounds=(left, right), method="bounded",
                          options={"xatol": 5e-3 * (b - a)})
    best = res.x if res.fun <= vals[k] else xs[k]
    return float(np.exp(best) if log_scale else best)
