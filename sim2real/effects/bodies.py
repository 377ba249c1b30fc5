"""Effects on the bodies and the mounting: an unmodelled payload, a wrong link mass, a tilted base.

  payload_mass     mass m at c (last link frame), principal moments I about c:
                   r = J_v^T m (a_o - g) + J_w^T ((R·m c) × (a_o - g)), linear in (m, m c)
                   + J_v^T (alpha × R m c + omega × (omega × R m c))
                   + J_w^T (R c × (alpha × R c + omega × (omega × R c))) m
                   (a_o: link origin acceleration); fitted in (m, c) with m >= 0 and c
                   bounded, since the last term is quadratic in c
  link_mass_error  r = dm · d ID / d m_link (numerical, through engine.set_link_mass)
  base_tilt        r = dg_x · G_x(q) + dg_y · G_y(q), G_* gravity torques for unit gravity
                   along x and y (through engine.set_gravity)
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from .base import Candidate, Fit, linear_candidate, linear_fit

G = np.array([0.0, 0.0, -9.81])
MAX_MASS = 50.0     # [kg]
MAX_COM = 0.4       # [m] from the last link's origin, per axis
MAX_PAYLOAD_INERTIA = 1.0   # [kg·m²] about the payload's COM, per principal axis
MIN_RATIO = 0.05    # a link keeps at least 5% of its nominal mass
MAX_TILT_G = 9.81 * np.sin(np.deg2rad(20))   # [m/s²] a mounting tilted by at most 20°


def payload_phi(ctx):
    return ctx.cached("payload", lambda: _payload_phi(ctx))


def _payload_phi(ctx):
    e, link = ctx.engine, ctx.last_link
    n = ctx.n
    jac = np.empty((n, 6, e.n_joints))
    rot = np.empty((n, 3, 3))
    # a measured angle can sit a little past a limit (encoder noise or offset at a stop), where
    # the engine refuses a reset; the link's orientation is taken at the nearest pose inside,
    # off by that excess only
    inside = np.clip(ctx.Q, e.model.lower, e.model.upper)
    for k in range(n):
        jac[k] = e.jacobian(link, ctx.Q[k])
        e.reset(inside[k])
        rot[k] = Rotation.from_quat(e.link_pose(link).quaternion, scalar_first=True).as_matrix()
    v = np.einsum("nij,nj->ni", jac[:, :3], ctx.DQ)
    w = np.einsum("nij,nj->ni", jac[:, 3:], ctx.DQ)
    acc = np.gradient(v, 1.0 / ctx.data.rate, axis=0)
    alpha = np.gradient(w, 1.0 / ctx.data.rate, axis=0)
    f = acc - G                                           # per unit mass
    phi = np.zeros((n, len(ctx.idx), 4))
    phi[:, :, 0] = np.einsum("nij,ni->nj", jac[:, :3], f)[:, ctx.idx]
    for a in range(3):
        ra = rot[:, :, a]                                 # R e_a in world
        # force from the COM offset: m (alpha × c + omega × (omega × c)), linear in m c
        fc = np.cross(alpha, ra) + np.cross(w, np.cross(w, ra))
        torque = np.cross(ra, f)                          # (R e_a) × m (a_o - g)
        phi[:, :, 1 + a] = (np.einsum("nij,ni->nj", jac[:, 3:], torque)
                            + np.einsum("nij,ni->nj", jac[:, :3], fc))[:, ctx.idx]
    # the payload's own inertia about its COM, principal axes along the link's:
    # I_a (R e_a)(R e_a)' alpha + omega x I_a (R e_a)(R e_a)' omega, linear in I_a
    spin = np.zeros((n, len(ctx.idx), 3))
    for a in range(3):
        ra = rot[:, :, a]
        moment = (ra * np.einsum("ni,ni->n", ra, alpha)[:, None]
                  + np.cross(w, ra) * np.einsum("ni,ni->n", ra, w)[:, None])
        spin[:, :, a] = np.einsum("nij,ni->nj", jac[:, 3:], moment)[:, ctx.idx]
    return phi, (jac, rot, w, alpha, spin)


def payload_rotational(kin, com, idx):
    """Per unit mass, the torque of a point mass's own rotational inertia about the link
    origin: J_w^T (a × (alpha × a + omega × (omega × a))), a = R c; quadratic in c."""
    jac, rot, w, alpha, _ = kin
    a = np.einsum("nij,j->ni", rot, np.asarray(com, dtype=float))
    moment = np.cross(a, np.cross(alpha, a) + np.cross(w, np.cross(w, a)))
    return np.einsum("nij,ni->nj", jac[:, 3:], moment)[:, idx]


def payload_monomials(x) -> np.ndarray:
    """The payload's prediction is linear in these 13 monomials of x = (m, c, I):
    m, m·c_a, m·c_a·c_b (a <= b), I_a."""
    m, c, inertia = x[0], x[1:4], x[4:7]
    quad = [c[a] * c[b] for a, b in _PAIRS]
    return np.concatenate([[m], m * c, m * np.asarray(quad), inertia])


_PAIRS = [(a, b) for a in range(3) for b in range(a, 3)]


def payload_basis(phi, kin, idx) -> np.ndarray:
    """(N, n_fitted, 13) columns that `payload_monomials` weighs: the prediction of
    `_payload_candidate` is basis @ monomials(x), the same sum as the per-sample formula,
    regrouped so that a fit needs no pass over the samples per trial x."""
    jac, rot, w, alpha, spin = kin
    turn = [np.cross(alpha, rot[:, :, b]) + np.cross(w, np.cross(w, rot[:, :, b]))
            for b in range(3)]
    jw = jac[:, 3:]

    def quad(a, b):  # J_w^T (R e_a × (alpha × R e_b + omega × (omega × R e_b)))
        return np.einsum("nij,ni->nj", jw, np.cross(rot[:, :, a], turn[b]))[:, idx]
    cols = [phi[:, :, 0], *(phi[:, :, 1 + a] for a in range(3))]
    cols += [quad(a, a) if a == b else quad(a, b) + quad(b, a) for a, b in _PAIRS]
    cols += [spin[:, :, a] for a in range(3)]
    return np.stack(cols, axis=2)


def _payload_candidate(ctx):
    """Fitted in (m, c, I) directly, with m >= 0, the COM within MAX_COM of the flange and
    principal moments I >= 0 about it (axes along the link's): the linear form in (m, m·c)
    alone lets a vanishing mass carry a finite moment, which is no payload at all, and a real
    payload's own inertia, left out, shows up as armature on the wrist. The linear fit starts
    the bounded nonlinear one.

    The prediction is basis @ monomials(x) (`payload_basis`). On the train samples, joint j's
    columns factor once as B_j = Q_j R_j, so its weighted squared residual w_j·|r_j - B_j g|²
    is w_j·(|Q_jᵀr_j - R_j g|² + |r_j - Q_j Q_jᵀr_j|²). The bounded least squares runs on those
    13 rows per joint (plus one for the part of r outside the columns) instead of N per joint:
    the same cost, gradient and Gauss-Newton model at every x, so the same iterates up to
    rounding, at a fraction of the cost."""
    holder = {}

    def predict(x, basis=None):
        return (holder["basis"] if basis is None else basis) @ payload_monomials(x)

    def factors(ctx, basis=None):
        """Per fitted joint, (Q_j, R_j) of its basis on the train samples."""
        if basis is not None:   # net of refitted findings: changes with them, not kept
            return [np.linalg.qr(basis[ctx.train][:, j]) for j in range(basis.shape[1])]
        if "qr" not in holder:
            basis = holder["basis"][ctx.train]
            holder["qr"] = [np.linalg.qr(basis[:, j]) for j in range(basis.shape[1])]
        return holder["qr"]

    def fitter(r, ctx, warm=None):
        if "phi" not in holder:
            holder["phi"], kin = payload_phi(ctx)
            holder["basis"] = payload_basis(holder["phi"], kin, ctx.idx)
        sw = np.sqrt(ctx.weights)
        mask = ctx.train
        net = ctx.partial_out(holder["basis"]) if ctx.partial else None
        if warm:
            x0 = np.asarray(warm)
        else:
            theta, _ = linear_fit(ctx.partial_out(holder["phi"]), r, ctx.weights, mask,
                                  [0.0, -np.inf, -np.inf, -np.inf])
            m0 = max(float(theta[0]), 1e-3)
            x0 = np.concatenate([[m0], np.clip(theta[1:] / m0, -0.9 * MAX_COM, 0.9 * MAX_COM),
                                 [1e-5] * 3])
        rm = r[mask]
        qr = factors(ctx, net)
        proj = [q.T @ rm[:, j] for j, (q, _) in enumerate(qr)]
        outside = np.sqrt(sum(sw[j] ** 2 * float(((rm[:, j] - q @ proj[j]) ** 2).sum())
                              for j, (q, _) in enumerate(qr)))
        qb = np.concatenate([sw[j] * proj[j] for j in range(len(qr))])
        rw = np.vstack([sw[j] * upper for j, (_, upper) in enumerate(qr)])
        res = least_squares(lambda x: np.append(qb - rw @ payload_monomials(x), outside),
                            x0, bounds=([0.0] + [-MAX_COM] * 3 + [0.0] * 3,
                                        [MAX_MASS] + [MAX_COM] * 3 + [MAX_PAYLOAD_INERTIA] * 3),
                            x_scale=[1.0, 0.05, 0.05, 0.05, 1e-3, 1e-3, 1e-3], max_nfev=80)
        x = res.x
        bound = None
        if x[0] >= 0.999 * MAX_MASS or np.any(np.abs(x[1:4]) >= 0.999 * MAX_COM):
            bound = f"payload mass <= {MAX_MASS} kg, COM within {MAX_COM} m"
        return Fit({"mass": float(x[0]), "com": [float(c) for c in x[1:4]],
                    "inertia": [float(i) for i in x[4:7]]}, predict(x, net), 7, tuple(x), bound,
                   own=None if net is None else predict(x))

    return Candidate("payload_mass", None, ctx.last_link, fitter)


def link_mass_phi(ctx, link):
    return ctx.cached(("link_mass", link), lambda: _link_mass_phi(ctx, link))


def _link_mass_phi(ctx, link):
    """d ID / d m_link, or zeros when the link's mass has no gravity effect here: then only its
    inertia about the joint axes is seen, which is the armature's signature, not a mass's
    (the first link of an arm with a vertical first axis)."""
    e = ctx.engine
    m0 = e.link_mass(link)
    dm = max(0.05 * m0, 0.01)
    g0 = gravity_torques(ctx)
    e.set_link_mass(link, m0 + dm)
    try:
        moved = ctx.inverse_dynamics()
        g1 = np.array([e.gravity_torques(q)[ctx.idx] for q in ctx.Q])
    finally:
        e.set_link_mass(link, m0)
    phi = (moved - ctx.base_id()) / dm
    if np.sqrt(np.mean((g1 - g0) ** 2)) < 0.05 * np.sqrt(np.mean((moved - ctx.base_id()) ** 2)):
        return np.zeros(phi.shape + (1,))
    return phi[:, :, None]


def gravity_torques(ctx) -> np.ndarray:
    """The nominal model's gravity torques at every sample, (N, n_fitted), computed once."""
    return ctx.cached("gravity", lambda: np.array([ctx.engine.gravity_torques(q)[ctx.idx]
                                                   for q in ctx.Q]))


def tilt_phi(ctx):
    return ctx.cached("tilt", lambda: _tilt_phi(ctx))


def _tilt_phi(ctx):
    e = ctx.engine
    g0 = np.array(e.gravity, dtype=float)
    cols = []
    try:
        for axis in (np.array([1.0, 0, 0]), np.array([0, 1.0, 0])):
            e.set_gravity(axis)
            cols.append(np.array([e.gravity_torques(q)[ctx.idx] for q in ctx.Q]))
    finally:
        e.set_gravity(g0)
    return np.stack(cols, axis=2)


def _tilt_params(th):
    gx, gy = float(th[0]), float(th[1])
    return {"angle_x": float(-np.arcsin(np.clip(gy / 9.81, -1, 1))),
            "angle_y": float(np.arcsin(np.clip(gx / 9.81, -1, 1))),
            "tilt": float(np.arctan2(np.hypot(gx, gy), 9.81))}


def candidates(ctx):
    out = [_payload_candidate(ctx),
           linear_candidate("base_tilt", None, None, lambda: tilt_phi(ctx), _tilt_params,
                            lower=[-MAX_TILT_G] * 2, upper=[MAX_TILT_G] * 2)]
    for link, joint in ctx.links:
        m0 = ctx.engine.link_mass(link)
        if m0 <= 0:
            continue
        out.append(linear_candidate(
            "link_mass_error", joint, link, lambda link=link: link_mass_phi(ctx, link),
            lambda th, m0=m0: {"delta_mass": float(th[0]), "ratio": float(1 + th[0] / m0)},
            lower=[-(1 - MIN_RATIO) * m0], upper=[20 * m0]))
    return out
