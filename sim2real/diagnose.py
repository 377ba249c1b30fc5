"""Sim-to-real gap diagnosis by inverse-dynamics residuals.

1. Condition the log: resample to a uniform grid, zero-phase low-pass q and tau alike,
   differentiate q twice (logged dq is not trusted).
2. Residual r = tau_log - (ID(q, dq, ddq) + the model's own joint damping, friction, armature).
3. Where: share of the squared residual by joint and by phase of motion.
4. Which: greedy forward selection over every (effect, location) hypothesis of the catalogue.
   Each is fitted on the first part of the log and scored on the held-out tail; the one that
   removes most held-out residual is kept if it is significant, its prediction is subtracted,
   and the search repeats.
"""

from __future__ import annotations

import logging
import time as _time
from dataclasses import dataclass, field

import numpy as np

from physics_bridge import load_robot_model, make_engine
from physics_bridge.errors import InvalidArgument
from .effects import INFO, build_candidates
from .effects.base import Context, weighted_sse
from .log_io import LogError, TrajectoryLog, read_log
from .signals import condition, lowpass, velocity_lag

log = logging.getLogger(__name__)

METRIC = "rms_torque_residual_Nm (held-out tail)"
PHASES = ("near_torque_limit", "velocity_reversal", "high_acceleration", "high_speed", "static",
          "cruise")


@dataclass(frozen=True)
class Settings:
    """Diagnosis knobs. cutoff [Hz] of the zero-phase filter; rate [Hz] of the analysis grid;
    holdout: fraction of the log (its tail) kept for scoring; the significance thresholds."""

    holdout: float = 0.3
    cutoff: float = 8.0
    rate: float = 200.0
    max_findings: int = 3
    min_reduction: float = 0.15      # on the joints the effect touches (held-out)
    min_gain: float = 0.04           # share of the total weighted held-out residual removed
    min_snr: float = 1.0             # removed held-out RMS over the noise floor

    def __post_init__(self):
        if not 0.05 <= self.holdout <= 0.7:
            raise InvalidArgument(f"holdout must be in [0.05, 0.7], got {self.holdout}")


@dataclass
class Diagnosis:
    """The result, as in the JSON output, plus arrays for the report."""

    gap: dict
    where: list
    findings: list
    unexplained: float
    warnings: list = field(default_factory=list)
    series: dict = field(default_factory=dict)
    runtime: float = 0.0

    def to_json(self) -> dict:
        return {"gap": self.gap, "where": self.where, "findings": self.findings,
                "unexplained": self.unexplained, "warnings": self.warnings}


def _rms(x, mask=None) -> float:
    x = x if mask is None else x[mask]
    return float(np.sqrt(np.mean(x ** 2))) if x.size else 0.0


def phase_labels(ctx_data, tau, effort):
    """(N, n_logged) phase index into PHASES for every sample and joint."""
    dq, ddq = ctx_data.dq, ctx_data.ddq
    vmax = np.abs(dq).max(axis=0) + 1e-9
    amax = np.abs(ddq).max(axis=0) + 1e-9
    tmax = np.abs(tau).max(axis=0) + 1e-9
    lab = np.full(dq.shape, PHASES.index("cruise"))
    still = (np.abs(dq) < 0.02).all(axis=1)[:, None] & np.ones_like(dq, dtype=bool)
    rules = [
        ("static", still),
        ("high_speed", np.abs(dq) > 0.6 * vmax),
        ("high_acceleration", np.abs(ddq) > 0.6 * amax),
        ("velocity_reversal", (np.abs(dq) < 0.08 * vmax) & ~still),
        ("near_torque_limit", (np.abs(tau) > 0.85 * tmax) | (np.abs(tau) > 0.9 * effort)),
    ]
    for name, mask in rules:  # later rules win
        lab[mask] = PHASES.index(name)
    return lab


def _noise_floor(trajectory_tau_fine, cutoff, rate):
    """Std of torque noise per joint after the analysis filter [N·m]."""
    hf = trajectory_tau_fine - lowpass(trajectory_tau_fine, min(40.0, 0.4 * rate), rate)
    sigma = 1.4826 * np.median(np.abs(hf - np.median(hf, axis=0)), axis=0)
    return sigma * np.sqrt(2.0 * cutoff / rate)


def prepare(model_path, trajectory: TrajectoryLog, backend: str, settings: Settings):
    """Engine, context and nominal residual for a validated log."""
    robot = load_robot_model(model_path)
    engine = make_engine(backend, robot, dt=1e-3, ground=False)
    names = list(trajectory.joint_names)
    idx = [robot.joint_names.index(n) for n in names]
    fine = condition(trajectory, settings.cutoff)
    step = max(1, int(round(fine.rate / settings.rate)))
    data = fine.decimate(step)
    # drop the filter's edge transients
    edge = int(0.25 * data.rate)
    keep = slice(edge, len(data.t) - edge)
    data = type(data)(data.t[keep], data.q[keep], data.dq[keep], data.ddq[keep],
                      data.tau[keep], data.rate, data.cutoff)
    n, nj = len(data.t), robot.joint_names
    Q, DQ, DDQ = (np.zeros((n, len(nj))) for _ in range(3))
    Q[:, idx], DQ[:, idx], DDQ[:, idx] = data.q, data.dq, data.ddq
    split = data.t[0] + (1 - settings.holdout) * (data.t[-1] - data.t[0])
    train = data.t < split
    from .signals import resample
    _, _, tau_rs, _ = resample(trajectory, fine.rate)
    tau_light = lowpass(tau_rs, 40.0, fine.rate)
    sigma = _noise_floor(tau_rs, settings.cutoff, fine.rate)
    scale = np.sqrt(np.mean(data.tau ** 2, axis=0)) + 1e-6
    floor = np.maximum(sigma, 3e-4 * scale + 3e-3)
    weights = 1.0 / floor ** 2
    links = [(robot.joints[i].child, robot.joints[i].name) for i in idx]
    ctx = Context(engine, idx, names, data, fine, Q, DQ, DDQ, train, weights, scale, links,
                  robot.joints[idx[-1]].child, tau_light, tau_rs)
    nominal = (ctx.base_id() + robot.damping[idx] * data.dq
               + robot.friction[idx] * np.tanh(data.dq / 0.02) + robot.armature[idx] * data.ddq)
    residual = data.tau - nominal
    return robot, engine, ctx, residual, floor


def _affected(pred, ctx) -> np.ndarray:
    """Logged joints on which a prediction is material (at least 10% of its largest)."""
    size = np.sqrt(np.mean(pred ** 2, axis=0) * ctx.weights)
    return size >= 0.1 * size.max() if size.max() > 0 else np.zeros(len(size), bool)


def diagnose_log(model_path, trajectory: TrajectoryLog, backend: str = "mujoco",
                 settings: Settings | None = None, progress=None) -> Diagnosis:
    """Diagnose a validated log against the model at `model_path`."""
    start = _time.perf_counter()
    settings = settings or Settings()
    robot, engine, ctx, r0, floor = prepare(model_path, trajectory, backend, settings)
    warnings = list(trajectory.warnings)
    lag = velocity_lag(trajectory, ctx.fine)
    if lag is not None and lag > 0.002:
        warnings.append(f"logged dq lags the derivative of q by {lag * 1e3:.0f} ms; "
                        "velocities were recomputed from q")
    test = ~ctx.train
    names = ctx.names
    moving = np.ptp(ctx.data.q, axis=0) > 0.05
    if not moving.any():
        raise LogError("no logged joint moves more than 0.05 rad: the log is not exciting "
                       "enough to identify any effect")
    if np.abs(ctx.data.ddq).max() < 0.2:
        warnings.append("accelerations stay below 0.2 rad/s²: inertial effects (armature, "
                        "payload inertia) cannot be separated")

    per_joint = {n: _rms(r0[:, j], test) for j, n in enumerate(names)}
    total_before = _rms(r0, test)
    labels = phase_labels(ctx.data, ctx.data.tau, robot.effort_limits[ctx.idx])
    where = []
    energy = (r0 ** 2)
    tot = energy.sum() + 1e-300
    for j, n in enumerate(names):
        for p, phase in enumerate(PHASES):
            share = float(energy[labels[:, j] == p, j].sum() / tot)
            if share >= 0.03:
                where.append({"joint": n, "phase": phase, "share": round(share, 4)})
    where.sort(key=lambda w: -w["share"])

    cands = build_candidates(ctx)
    findings, selected = [], []
    r = r0.copy()
    used = set()
    w = ctx.weights
    for round_ in range(settings.max_findings):
        base_sse = weighted_sse(r, w, test)
        scored = []
        iterator = progress(cands, f"round {round_ + 1}") if progress else cands
        for cand in iterator:
            if cand.label in used:
                continue
            fit = cand.fit(r, ctx)
            if fit is None:
                continue
            gain = base_sse - weighted_sse(r - fit.pred, w, test)
            scored.append((gain, cand, fit))
        if not scored:
            break
        scored.sort(key=lambda s: -s[0])
        gain, cand, fit = scored[0]
        aff = _affected(fit.pred, ctx)
        before = _rms(r[:, aff], test)
        after = _rms((r - fit.pred)[:, aff], test)
        reduction = 1 - after / before if before > 0 else 0.0
        snr = (before - after) / (np.sqrt(np.mean(floor[aff] ** 2)) + 1e-12)
        share = gain / (base_sse + 1e-300)
        log.info("best %s: gain share %.3f, reduction %.3f, snr %.1f", cand.label, share,
                 reduction, snr)
        if share < settings.min_gain or reduction < settings.min_reduction or snr < settings.min_snr:
            break
        runner_up = next((s for s in scored[1:] if s[1].effect != cand.effect), None)
        evidence = (f"removes {share:.0%} of the weighted held-out residual; "
                    f"{INFO[cand.effect].signature}")
        if runner_up is not None and gain > 0:
            evidence += (f"; next best other effect {runner_up[1].label} removes "
                         f"{runner_up[0] / (base_sse + 1e-300):.0%}")
        findings.append({
            "effect": cand.effect, "joint": cand.joint, "link": cand.link,
            "params": _round_params(fit.params),
            "gap_before": round(before, 5), "gap_after": round(after, 5),
            "reduction": round(float(reduction), 4), "evidence": evidence,
            "joints_affected": [n for n, a in zip(names, aff) if a]})
        selected.append([cand, fit])
        used.add(cand.label)
        r = _backfit(selected, r0, ctx) if len(selected) > 1 else r - fit.pred
    total_after = _rms(r, test)
    engine.close()
    gap = {"metric": METRIC, "total": round(total_before, 5),
           "per_joint": {k: round(v, 5) for k, v in per_joint.items()},
           "total_after": round(total_after, 5),
           "per_joint_after": {n: round(_rms(r[:, j], test), 5) for j, n in enumerate(names)}}
    unexplained = total_after / total_before if total_before > 0 else 0.0
    series = {"t": ctx.data.t, "residual": r0, "residual_after": r, "labels": labels,
              "names": names, "split": float(ctx.data.t[ctx.train].max())}
    return Diagnosis(gap, where[:10], findings, round(float(unexplained), 4), warnings, series,
                     _time.perf_counter() - start)


def _backfit(selected, r0, ctx, sweeps: int = 2):
    """Refit each selected effect on the residual left by the others (coordinate descent), so
    that an effect found early does not keep absorbing the signature of one found later.
    Updates the fits in place (params are not changed in the findings: those report the
    sequential fit whose held-out gap they state); returns the residual."""
    for _ in range(sweeps):
        for item in selected:
            others = sum(f.pred for c, f in selected if c is not item[0])
            refit = item[0].fit(r0 - others, ctx)
            if refit is not None:
                item[1] = refit
    return r0 - sum(f.pred for _, f in selected)


def _round_params(p: dict) -> dict:
    out = {}
    for k, v in p.items():
        if isinstance(v, list):
            out[k] = [round(float(x), 6) for x in v]
        else:
            out[k] = float(f"{v:.6g}") if np.isfinite(v) else None
    return out


def diagnose(model_path, log_path, backend: str = "mujoco", settings: Settings | None = None,
             progress=None) -> Diagnosis:
    """Read, validate and diagnose a log file; raises LogError on a log that cannot be used."""
    robot = load_robot_model(model_path)
    trajectory = read_log(log_path, list(robot.joint_names), robot.effort_limits)
    return diagnose_log(model_path, trajectory, backend, settings, progress)
