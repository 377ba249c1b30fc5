"""Hypotheses and their fits: every effect turns into regressors on the torque residual."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import lsq_linear

log = logging.getLogger(__name__)


@dataclass
class Context:
    """What the candidates need: the engine (nominal model), conditioned data at the analysis
    rate (`data`) and at the log rate (`fine`), full joint arrays, the train mask and the
    per-joint residual weights."""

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
    scale: np.ndarray            # per logged joint: RMS torque [N·m]
    links: list                  # (link, parent joint) of the moving links
    last_link: str
    tau_light: np.ndarray        # log-rate torque, lightly filtered, (N_fine, n_logged)
    tau_raw: np.ndarray          # log-rate torque, resampled only, (N_fine, n_logged)
    _cache: dict = field(default_factory=dict)

    @property
    def n(self) -> int:
        return self.Q.shape[0]

    def inverse_dynamics(self, Q=None, DQ=None, DDQ=None) -> np.ndarray:
        """Rigid-body torques at every sample, (N, n_logged)."""
        Q = self.Q if Q is None else Q
        DQ = self.DQ if DQ is None else DQ
        DDQ = self.DDQ if DDQ is None else DDQ
        e = self.engine
        return np.array([e.inverse_dynamics(Q[k], DQ[k], DDQ[k])[self.idx]
                         for k in range(Q.shape[0])])

    def base_id(self) -> np.ndarray:
        if "id" not in self._cache:
            self._cache["id"] = self.inverse_dynamics()
        return self._cache["id"]

    def joint_column(self, j: int, values: np.ndarray) -> np.ndarray:
        """(N, n_logged, 1) regressor that is `values` on logged joint j and zero elsewhere."""
        phi = np.zeros((self.n, len(self.idx), 1))
        phi[:, j, 0] = values
        return phi


@dataclass
class Fit:
    """A fitted hypothesis: physical params, its predicted residual (N, n_logged), and how
    many parameters it used."""

    params: dict
    pred: np.ndarray
    k: int


def weighted_sse(r: np.ndarray, w: np.ndarray, mask: np.ndarray) -> float:
    return float(((r[mask] ** 2) * w).sum())


def linear_fit(phi: np.ndarray, r: np.ndarray, w: np.ndarray, mask: np.ndarray,
               lower=None, upper=None):
    """Weighted least squares r ≈ phi·theta over `mask`, with optional bounds; (theta, pred)."""
    p = phi.shape[2]
    sw = np.sqrt(w)[None, :, None]
    a = (phi[mask] * sw).reshape(-1, p)
    b = (r[mask] * sw[..., 0]).reshape(-1)
    norm = np.linalg.norm(a, axis=0)
    norm[norm == 0] = 1.0
    lo = -np.inf * np.ones(p) if lower is None else np.asarray(lower, float) * norm
    hi = np.inf * np.ones(p) if upper is None else np.asarray(upper, float) * norm
    res = lsq_linear(a / norm, b, bounds=(lo, hi), method="bvls" if p <= 8 else "trf")
    theta = res.x / norm
    return theta, np.einsum("njp,p->nj", phi, theta)


@dataclass
class Candidate:
    """One hypothesis: an effect at a joint or link. `fitter(r, ctx)` returns a Fit or None."""

    effect: str
    joint: str | None
    link: str | None
    fitter: Callable

    def fit(self, r, ctx) -> Fit | None:
        return self.fitter(r, ctx)

    @property
    def label(self) -> str:
        where = self.link or self.joint
        return f"{self.effect}@{where}" if where else self.effect


def linear_candidate(effect, joint, link, phi_fn, to_params, lower=None, upper=None):
    """A hypothesis whose residual is linear in its parameters; phi is built lazily."""
    holder = {}

    def fitter(r, ctx):
        if "phi" not in holder:
            holder["phi"] = phi_fn()
        phi = holder["phi"]
        if not np.any(phi):
            return None
        theta, pred = linear_fit(phi, r, ctx.weights, ctx.train, lower, upper)
        return Fit(to_params(theta), pred, phi.shape[2])

    return Candidate(effect, joint, link, fitter)
